"""Reference data for clients (``/meta``): settings, phases, rating meanings, test scenarios,
strategies, stop reasons, trial event kinds and the walk timing.

Read-only and the same for everybody (it is the paper's vocabulary and the product's, no study
data), so the browser can label settings in physical units, draw phase windows, offer the Table VI
scenarios and the strategies, and word stops and timeline events without hard-coding them.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response

from gaitloop.api.schemas import MetaOut
from gaitloop.core.phases import PHASE_LABELS, PHASE_WINDOWS, PHASES, RATING_MEANINGS
from gaitloop.core.protocol import (
    DEFAULT_STRATEGY,
    LIVE_STRATEGIES,
    OBSERVATION_LABELS,
    RATED_S,
    READS_RATINGS,
    SCENARIOS,
    STOP_REASONS,
    STRATEGY_LABELS,
    TRANSIENT_S,
)
from gaitloop.core.settings import FIXED_DEFAULTS, FIXED_SETTINGS, SETTINGS, SettingSpec
from gaitloop.runtime.events import EPHEMERAL_KINDS, TRIAL_EVENT_KINDS
from gaitloop.study.subjects import CODE_INPUT_PATTERN, CODE_RULE
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, tags=["meta"])


def _spec(s: SettingSpec, symbol: str | None) -> dict[str, Any]:
    return {"key": s.key, "label": s.label, "unit": s.unit, "step": s.step, "lo": s.lo,
            "hi": s.hi, "decimals": s.decimals, "resolution": s.resolution,
            "input_step": s.input_step, "symbol": symbol}


def _strategy(name: str) -> dict[str, Any]:
    return {"name": name, "label": STRATEGY_LABELS[name], "live": name in LIVE_STRATEGIES,
            "default": name == DEFAULT_STRATEGY, "reads_ratings": name in READS_RATINGS}


def meta() -> dict[str, Any]:
    """The reference data as one JSON-ready mapping."""
    return {
        "settings": [_spec(s, f"s{i}") for i, s in enumerate(SETTINGS, start=1)],
        "fixed_settings": [{**_spec(s, None), "default": FIXED_DEFAULTS[s.key]}
                           for s in FIXED_SETTINGS],
        "phases": [{"code": p.value, "label": PHASE_LABELS[p],
                    "window": list(PHASE_WINDOWS[p])} for p in PHASES],
        "ratings": [{"value": v, "meaning": m} for v, m in sorted(RATING_MEANINGS.items())],
        "observations": [{"name": k, "label": v} for k, v in OBSERVATION_LABELS.items()],
        "scenarios": [{"number": sc.number, "title": sc.title,
                       "observations": list(sc.observations),
                       "rule": [{"setting": k, "direction": d} for k, d in sc.rule]}
                      for sc in SCENARIOS],
        "strategies": [_strategy(name) for name in STRATEGY_LABELS],
        "stop_reasons": [{"code": code, "headline": head, "explanation": text}
                         for code, (head, text) in STOP_REASONS.items()],
        "event_kinds": [{"kind": k, "meaning": v, "persisted": k not in EPHEMERAL_KINDS}
                        for k, v in TRIAL_EVENT_KINDS.items()],
        # Paper Appendix: 15 s transient, then the 60 s rated walk; a live trial measures the
        # same rated window.
        "timing": {"transient_s": TRANSIENT_S, "rating_window_s": RATED_S,
                   "trial_measure_s": RATED_S,
                   # wall-clock seconds without a sample while a step is measured before the
                   # live view says "no samples arriving" (adapters stream every ~0.1–1 s)
                   "no_samples_s": 20},
        "subject_code": {"pattern": CODE_INPUT_PATTERN, "rule": CODE_RULE},
    }


@router.get("/meta", response_model=MetaOut,
            summary="Settings, phases, ratings, scenarios, strategies, stops, event kinds")
def get_meta(response: Response) -> dict[str, Any]:
    """Settings in their fixed order (paper Table I) with unit, device step and range; the four
    rated phases with their gait-index windows (Fig. 5); the rating scale (§IV-B); the Table VI
    observations and the ten test scenarios with the therapists' expected adaptations; the
    strategies (label, whether a live trial may run it, the default, whether it reads the walk's
    ratings); the stop reasons in words; the trial event kinds with their meaning; protocol
    timing in seconds (Appendix)."""
    response.headers["Cache-Control"] = "public, max-age=3600"
    return meta()
