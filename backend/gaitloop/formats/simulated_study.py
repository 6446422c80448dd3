"""A simulated study in the tidy-table format: what ``gaitloop simulate study`` writes."""

from __future__ import annotations

from typing import Any

from gaitloop.core.features import FEATURE_NAMES
from gaitloop.core.phases import PHASES
from gaitloop.core.settings import FIXED_DEFAULTS, SETTING_KEYS
from gaitloop.formats.tidy import TidyTables
from gaitloop.sim.study import SimulatedStudy
from gaitloop.sim.subjects import chart_body

__all__ = ["study_tables"]


def study_tables(study: SimulatedStudy, *, raw: bool = False) -> TidyTables:
    """The study in the tidy-table format (:mod:`gaitloop.formats.tidy`); ``raw`` keeps the
    recordings of conditions that kept theirs."""
    t = TidyTables(metadata={"source": "gaitloop.sim", "seed": study.seed,
                             "raters": [r.name for r in study.raters]})
    ipg = study.ipg()
    for s in study.subjects:
        h, m = chart_body(s)
        row = {"subject": s.code, "height_m": h, "mass_kg": m, "age_y": s.age, "sex": s.sex}
        row.update({f"ipg_{k}": float(v) for k, v in zip(SETTING_KEYS, ipg[s.code], strict=True)})
        t.subjects.append(row)
    for c in study.conditions:
        cid = f"{c.subject}/{c.index:02d}"
        row = {"condition": cid, "subject": c.subject, "set_index": c.index, "set_group": c.group,
               "ground_truth_index": c.ground_truth, "lgps_deg": c.lgps_deg, **FIXED_DEFAULTS}
        row.update({k: float(v) for k, v in zip(SETTING_KEYS, c.settings, strict=True)})
        t.conditions.append(row)
        for li, leg in enumerate(("left", "right")):
            for pi, ph in enumerate(PHASES):
                fr: dict[str, Any] = {"condition": cid, "leg": leg, "phase": ph.value}
                fr.update({n: float(x) for n, x in zip(FEATURE_NAMES, c.features[li, pi], strict=True)})
                t.features.append(fr)
        for rater, r in sorted(c.ratings.items()):
            for pi, ph in enumerate(PHASES):
                t.ratings.append({"condition": cid, "rater": rater, "phase": ph.value, "rating": int(r[pi])})
        if raw and c.recording is not None:
            t.recordings[cid] = c.recording
    return t
