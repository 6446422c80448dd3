"""Reference data for clients (``/meta``): settings, phases, rating meanings, test scenarios,
strategies, stop reasons, trial event kinds, the walk timing, and the product's lists: roles,
protocols, devices and their speed-ups, answers, job statuses, subject field limits, session
kinds — each read from the server's one definition.

Read-only and the same for everybody (it is the paper's vocabulary and the product's, no study
data), so the browser can label settings in physical units, draw phase windows, offer the Table VI
scenarios and the strategies, and word stops and timeline events without hard-coding them.
"""

from __future__ import annotations

from typing import Any, get_args

import annotated_types as at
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
from gaitloop.core.trials import RESPONSE_LABELS, RESPONSES
from gaitloop.db.models import ROLE_LABELS, ROLES
from gaitloop.db.models.learning import JOB_FINAL_STATUSES, JOB_STATUS_LABELS, JOB_STATUSES
from gaitloop.db.models.study import SESSION_KIND_LABELS, SESSION_KINDS
from gaitloop.runtime.events import EPHEMERAL_KINDS, TRIAL_EVENT_KINDS
from gaitloop.study.protocol_plans import (
    DEFAULT_PROTOCOL,
    PROTOCOL_DESCRIPTIONS,
    PROTOCOL_LABELS,
    PROTOCOLS,
)
from gaitloop.study.subject_schemas import Sex, SubjectIn
from gaitloop.study.subjects import CODE_INPUT_PATTERN, CODE_RULE
from gaitloop.trials.schemas import (
    DEVICE_LABELS,
    DEVICES,
    SPEEDUP_MAX,
    SPEEDUP_MIN,
    VIRTUAL_SPEEDUPS,
)
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, tags=["meta"])


def _spec(s: SettingSpec, symbol: str | None) -> dict[str, Any]:
    return {"key": s.key, "label": s.label, "unit": s.unit, "step": s.step, "lo": s.lo,
            "hi": s.hi, "decimals": s.decimals, "resolution": s.resolution,
            "input_step": s.input_step, "symbol": symbol}


def _strategy(name: str) -> dict[str, Any]:
    return {"name": name, "label": STRATEGY_LABELS[name], "live": name in LIVE_STRATEGIES,
            "default": name == DEFAULT_STRATEGY, "reads_ratings": name in READS_RATINGS}


def _limits(name: str) -> dict[str, Any]:
    """The bounds of a number field of a new subject, read from its schema (SubjectIn)."""
    out: dict[str, Any] = {"min": None, "min_exclusive": False, "max": None,
                           "max_exclusive": False}
    for m in SubjectIn.model_fields[name].metadata:
        if isinstance(m, at.Gt | at.Ge):
            out["min"], out["min_exclusive"] = (m.gt, True) if isinstance(m, at.Gt) else (m.ge, False)
        elif isinstance(m, at.Lt | at.Le):
            out["max"], out["max_exclusive"] = (m.lt, True) if isinstance(m, at.Lt) else (m.le, False)
    return out


def _subject_fields() -> dict[str, Any]:
    code_max = next(m.max_length for m in SubjectIn.model_fields["code"].metadata
                    if isinstance(m, at.MaxLen))
    return {"height_cm": _limits("height_cm"), "weight_kg": _limits("weight_kg"),
            "age_years": _limits("age_years"), "sex": list(get_args(Sex)),
            "sex_default": SubjectIn.model_fields["sex"].default, "code_max_length": code_max}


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
        "roles": [{"name": r, "label": ROLE_LABELS[r]} for r in ROLES],
        "protocols": [{"name": p, "label": PROTOCOL_LABELS[p],
                       "description": PROTOCOL_DESCRIPTIONS[p], "default": p == DEFAULT_PROTOCOL}
                      for p in PROTOCOLS],
        "devices": [{"name": d, "label": DEVICE_LABELS[d],
                     "speedups": list(VIRTUAL_SPEEDUPS) if d == "virtual" else None}
                    for d in DEVICES],
        "speedup": {"min": SPEEDUP_MIN, "max": SPEEDUP_MAX},
        "answers": [{"value": a, "label": RESPONSE_LABELS[a]} for a in RESPONSES],
        "job_statuses": [{"status": s, "label": JOB_STATUS_LABELS[s],
                          "final": s in JOB_FINAL_STATUSES} for s in JOB_STATUSES],
        "subject_fields": _subject_fields(),
        "session_kinds": [{"name": k, "label": SESSION_KIND_LABELS[k]} for k in SESSION_KINDS],
    }


@router.get("/meta", response_model=MetaOut,
            summary="Settings, phases, ratings, scenarios, strategies, stops, event kinds")
def get_meta(response: Response) -> dict[str, Any]:
    """Settings in their fixed order (paper Table I) with unit, device step and range; the four
    rated phases with their gait-index windows (Fig. 5); the rating scale (§IV-B); the Table VI
    observations and the ten test scenarios with the therapists' expected adaptations; the
    strategies (label, whether a live trial may run it, the default, whether it reads the walk's
    ratings); the stop reasons in words; the trial event kinds with their meaning; protocol
    timing in seconds (Appendix); the user roles, data-collection protocols, trial devices (with
    the virtual device's speed-ups and the accepted range), answers to a recommendation, job
    statuses, the limits of a new subject's fields and the session kinds."""
    response.headers["Cache-Control"] = "public, max-age=3600"
    return meta()
