"""The tidy-table study format: a directory of CSV files (one observation per row).

Used by ``gaitloop simulate study`` and by the study export. Column names are explicit and carry
their unit; see docs/simulator.md ("Tidy study format") for the data dictionary.

=================  ==========================================================================
file               columns
=================  ==========================================================================
subjects.csv       subject, height_m, mass_kg, age_y, sex, ipg_<setting> for the 7 settings
conditions.csv     condition, subject, set_index, set_group, <setting> for the 7 settings,
                   guidance_force, pelvic, ground_truth_index, lgps_deg
features.csv       condition, leg (left | right), phase (HS | MS | TO | MSW), 12 feature columns
                   named as ``gaitloop.core.features.FEATURE_NAMES``
ratings.csv        condition, rater, phase, rating (1–3)
study.json         format version, provenance (e.g. seed), units of every column
recordings/        optional, <condition with "/" → "_">.csv with the raw channels and time
=================  ==========================================================================

Setting columns use the keys and units of :mod:`gaitloop.core.settings` (hip_rom deg, hip_offset deg, knee_rom deg,
knee_offset deg, speed km/h, orthosis_speed –, bws kg, guidance_force %, pelvic cm).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gaitloop.core.features import FEATURE_NAMES
from gaitloop.core.phases import PHASES
from gaitloop.core.settings import FIXED_SETTINGS, SETTING_KEYS
from gaitloop.core.signals import CHANNEL_UNITS, Recording

__all__ = ["FORMAT_VERSION", "UNITS", "TidyTables", "read_tidy", "tidy_arrays", "write_tidy"]

FORMAT_VERSION = "gaitloop-tidy/1"
FIXED_KEYS = tuple(s.key for s in FIXED_SETTINGS)
SUBJECT_COLUMNS = ("subject", "height_m", "mass_kg", "age_y", "sex") + tuple(
    f"ipg_{k}" for k in SETTING_KEYS
)
CONDITION_COLUMNS = (
    ("condition", "subject", "set_index", "set_group")
    + SETTING_KEYS
    + FIXED_KEYS
    + ("ground_truth_index", "lgps_deg")
)
FEATURE_COLUMNS = ("condition", "leg", "phase") + FEATURE_NAMES
RATING_COLUMNS = ("condition", "rater", "phase", "rating")
_SETTING_UNITS = {
    "hip_rom": "deg", "hip_offset": "deg", "knee_rom": "deg", "knee_offset": "deg",
    "speed": "km/h", "orthosis_speed": "1", "bws": "kg", "guidance_force": "%", "pelvic": "cm",
}
_FEATURE_UNITS = {
    "power_mean": "W", "angle_min": "rad", "angle_max": "rad", "angle_range": "rad",
    "torque_mean": "N·m", "torque_var": "N²·m²",
}
UNITS: dict[str, str] = {
    "height_m": "m", "mass_kg": "kg", "age_y": "year", "rating": "1 (1–3)",
    "ground_truth_index": "1 (lower is better)", "lgps_deg": "deg", "set_index": "1",
    **_SETTING_UNITS,
    **{f"ipg_{k}": _SETTING_UNITS[k] for k in SETTING_KEYS},
    **{n: _FEATURE_UNITS[n.split("_", 1)[1]] for n in FEATURE_NAMES},
}


@dataclass
class TidyTables:
    """Rows of the four tables (lists of dicts keyed by column), metadata and optional raw
    recordings by condition id."""

    subjects: list[dict] = field(default_factory=list)
    conditions: list[dict] = field(default_factory=list)
    features: list[dict] = field(default_factory=list)
    ratings: list[dict] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)
    recordings: dict[str, Recording] = field(default_factory=dict)


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[dict]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns), extrasaction="raise")
        w.writeheader()
        for r in rows:
            w.writerow({k: _fmt(r.get(k, "")) for k in columns})


def _fmt(v: object) -> object:
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    if isinstance(v, np.integer):
        return int(v)
    return v


def _read_csv(path: Path, columns: tuple[str, ...]) -> list[dict]:
    with path.open(newline="") as fh:
        rd = csv.DictReader(fh)
        missing = [c for c in columns if c not in (rd.fieldnames or [])]
        if missing:
            raise ValueError(f"{path.name}: missing column(s) {', '.join(missing)}")
        return list(rd)


def write_tidy(directory: str | Path, tables: TidyTables) -> Path:
    """Write the tables (and recordings) into ``directory`` (created if needed)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    _write_csv(d / "subjects.csv", SUBJECT_COLUMNS, tables.subjects)
    _write_csv(d / "conditions.csv", CONDITION_COLUMNS, tables.conditions)
    _write_csv(d / "features.csv", FEATURE_COLUMNS, tables.features)
    _write_csv(d / "ratings.csv", RATING_COLUMNS, tables.ratings)
    meta = {"format": FORMAT_VERSION, "units": UNITS, **tables.metadata}
    (d / "study.json").write_text(json.dumps(meta, indent=2, sort_keys=True))
    if tables.recordings:
        rd = d / "recordings"
        rd.mkdir(exist_ok=True)
        for cond, rec in tables.recordings.items():
            names = ["time"] + sorted(rec.channels)
            data = np.column_stack([rec.time] + [rec.channels[n] for n in sorted(rec.channels)])
            header = ",".join(f"{n} [{CHANNEL_UNITS.get(n, '')}]" for n in names)
            np.savetxt(rd / f"{cond.replace('/', '_')}.csv", data, delimiter=",", header=header,
                       comments="", fmt="%.6g")
    return d


def read_tidy(directory: str | Path) -> TidyTables:
    """Read a tidy study directory written by :func:`write_tidy` (recordings are not loaded)."""
    d = Path(directory)
    if not (d / "conditions.csv").exists():
        raise FileNotFoundError(f"{d} is not a tidy study directory (no conditions.csv)")
    meta = json.loads((d / "study.json").read_text()) if (d / "study.json").exists() else {}
    return TidyTables(
        subjects=_read_csv(d / "subjects.csv", SUBJECT_COLUMNS),
        conditions=_read_csv(d / "conditions.csv", CONDITION_COLUMNS),
        features=_read_csv(d / "features.csv", FEATURE_COLUMNS),
        ratings=_read_csv(d / "ratings.csv", RATING_COLUMNS),
        metadata=meta,
    )


def tidy_arrays(tables: TidyTables) -> dict[str, object]:
    """Rating samples (one per condition × rater) as arrays, features averaged over the legs:
    features (N, 4, 12) raw, settings (N, 7), ratings (N, 4), subject, condition, rater (N,),
    and physiological: subject → IPG settings (7,)."""
    phase_idx = {p.value: i for i, p in enumerate(PHASES)}
    feats: dict[str, np.ndarray] = {}
    counts: dict[str, np.ndarray] = {}
    for r in tables.features:
        c = r["condition"]
        if c not in feats:
            feats[c] = np.zeros((4, len(FEATURE_NAMES)))
            counts[c] = np.zeros(4)
        i = phase_idx[r["phase"]]
        feats[c][i] += [float(r[n]) for n in FEATURE_NAMES]
        counts[c][i] += 1
    settings = {r["condition"]: np.array([float(r[k]) for k in SETTING_KEYS]) for r in tables.conditions}
    subj = {r["condition"]: r["subject"] for r in tables.conditions}
    ratings: dict[tuple[str, str], np.ndarray] = {}
    for r in tables.ratings:
        key = (r["condition"], r["rater"])
        ratings.setdefault(key, np.zeros(4, dtype=int))[phase_idx[r["phase"]]] = int(r["rating"])
    keys = sorted(k for k in ratings if np.all(ratings[k] > 0))
    return {
        "features": np.array([feats[c] / counts[c][:, None] for c, _ in keys]),
        "settings": np.array([settings[c] for c, _ in keys]),
        "ratings": np.array([ratings[k] for k in keys]),
        "subject": np.array([subj[c] for c, _ in keys]),
        "condition": np.array([c for c, _ in keys]),
        "rater": np.array([r for _, r in keys]),
        "physiological": {
            r["subject"]: np.array([float(r[f"ipg_{k}"]) for k in SETTING_KEYS])
            for r in tables.subjects
        },
    }
