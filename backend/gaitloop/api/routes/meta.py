"""Reference data for clients (``/meta``): settings, phases, rating meanings, test scenarios.

Read-only and the same for everybody (it is the paper's vocabulary, no study data), so the
browser can label settings in physical units, draw phase windows and offer the Table VI scenarios
without hard-coding them.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response

from gaitloop.api.routing import TransactionRoute
from gaitloop.core.phases import PHASE_LABELS, PHASE_WINDOWS, PHASES, RATING_MEANINGS
from gaitloop.core.settings import FIXED_DEFAULTS, FIXED_SETTINGS, SETTINGS, SettingSpec

router = APIRouter(route_class=TransactionRoute, tags=["meta"])


def _spec(s: SettingSpec, symbol: str | None) -> dict[str, Any]:
    return {"key": s.key, "label": s.label, "unit": s.unit, "step": s.step, "lo": s.lo,
            "hi": s.hi, "decimals": s.decimals, "symbol": symbol}


def meta() -> dict[str, Any]:
    """The reference data as one JSON-ready mapping."""
    from gaitloop.services.trial_engine import EngineConfig
    from gaitloop.sim.observables import OBSERVATIONS
    from gaitloop.sim.protocols import SCENARIOS

    engine = EngineConfig()

    return {
        "settings": [_spec(s, f"s{i}") for i, s in enumerate(SETTINGS, start=1)],
        "fixed_settings": [{**_spec(s, None), "default": FIXED_DEFAULTS[s.key]}
                           for s in FIXED_SETTINGS],
        "phases": [{"code": p.value, "label": PHASE_LABELS[p],
                    "window": list(PHASE_WINDOWS[p])} for p in PHASES],
        "ratings": [{"value": v, "meaning": m} for v, m in sorted(RATING_MEANINGS.items())],
        "scenarios": [{"number": sc.number, "title": sc.title,
                       "observations": [o for o in sc.observations if o in OBSERVATIONS],
                       "rule": [{"setting": k, "direction": d} for k, d in sc.rule]}
                      for sc in SCENARIOS],
        # Paper Appendix: ~15 s transient, then ~60 s rated walk; live trials measure measure_s.
        "timing": {"transient_s": engine.transient_s, "rating_window_s": 60.0,
                   "trial_measure_s": engine.measure_s},
    }


@router.get("/meta", summary="Settings, phases, rating meanings and the Table VI scenarios")
def get_meta(response: Response) -> dict[str, Any]:
    """Settings in their fixed order (paper Table I) with unit, device step and range; the four
    rated phases with their gait-index windows (Fig. 5); the rating scale (§IV-B); the ten test
    scenarios (Table VI) with the therapists' expected adaptations; protocol timing (Appendix)."""
    response.headers["Cache-Control"] = "public, max-age=3600"
    return meta()
