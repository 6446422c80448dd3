"""Import an exported study (the data package zip of :mod:`gaitloop.exports.study_export`) into an
empty database.

Columns, types and the table order come from the export's schema
(:mod:`gaitloop.formats.table_schemas`, read through :mod:`.export_csv`), the signal files'
format from :mod:`.export_signals` — the same definitions the exporter writes with.

"Empty" means no subjects, sessions or models (accounts may exist). People become inactive
accounts named by their code (``P01``; ``P01-imported`` if that username is taken) that nobody can
sign in as. Rows are inserted in export order so that exporting the imported database again gives
identical tables. Recordings are restored from the package's signal files (checked against the
exported SHA-256); a recording without a signal file keeps its metadata and features, but no
samples (``n_samples`` as exported, empty data — the signal is not in the package).
"""

from __future__ import annotations

import io
import secrets
import zipfile
import zlib
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from gaitloop.accounts.users import hash_password
from gaitloop.core.features import FEATURE_NAMES
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.db.models import (
    Condition,
    ModelVersion,
    Rating,
    Recording,
    StudySession,
    Subject,
    Trial,
    TrialStep,
    User,
)
from gaitloop.db.rows import existing
from gaitloop.errors import DomainError
from gaitloop.exports.table_rows import map_raters
from gaitloop.formats.recording_blob import encode_recording
from gaitloop.formats.signal_files import read_signal_csv, signal_path
from gaitloop.formats.table_schemas import FIXED_KEYS, FORMAT, PHASE_CODES, TABLE_ORDER
from gaitloop.formats.tables_csv import read_csv_table
from gaitloop.runtime import audit
from gaitloop.study.protocol_plans import deviation_label

__all__ = ["ImportError_", "import_package", "read_package"]


class ImportError_(DomainError):
    """A data package that cannot be imported (not a gaitloop package, a bad table)."""


def read_package(source: str | Path | bytes) -> tuple[dict[str, list[dict[str, Any]]],
                                                       dict[str, str]]:
    """Typed rows per table and the signal files' text by export condition number."""
    data = source if isinstance(source, bytes) else Path(source).read_bytes()
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
    except zipfile.BadZipFile:
        raise ImportError_("invalid", "not a zip file (expected a gaitloop data package)") from None
    import json

    names = set(zf.namelist())
    if "datapackage.json" not in names:
        raise ImportError_("invalid", "the zip has no datapackage.json")
    meta = json.loads(zf.read("datapackage.json"))
    if (meta.get("gaitloop") or {}).get("format") != FORMAT:
        raise ImportError_("invalid", f"unsupported package format {(meta.get('gaitloop') or {}).get('format')!r}")
    tables = {}
    for t in TABLE_ORDER:
        if f"{t}.csv" not in names:
            raise ImportError_("invalid", f"the package has no {t}.csv")
        tables[t] = read_csv_table(t, zf.read(f"{t}.csv").decode("utf-8"))
    signals = {n: zf.read(n).decode("utf-8") for n in sorted(names) if n.startswith("signals/")}
    return tables, signals


def _free_number(db: Session, code: str) -> int | None:
    """The package's person code ``P07`` as this database's person number 7, if no account has
    it yet (then the person keeps their code); else None (the next free number is assigned)."""
    digits = code[1:] if code[:1] == "P" else ""
    if not digits.isdigit():
        return None
    taken = db.scalar(select(User.id).where(User.person_number == int(digits)))
    return None if taken is not None else int(digits)


def _condition_label(c: dict[str, Any]) -> str:
    """The label a condition is shown with: a protocol set's is made from its plan, as when it
    was planned here (``set_group`` holds the set's group code); otherwise ``set_group``."""
    plan = c["plan"] or {}
    if isinstance(plan.get("set"), int) and isinstance(plan.get("deviation"), dict):
        return deviation_label(plan["set"], plan["deviation"])
    return c["set_group"] or ""


def _when(v: str | None) -> datetime | None:
    return datetime.fromisoformat(v) if v else None


def import_package(db: Session, source: str | Path | bytes, actor: Any = "import") -> dict[str, int]:
    """Insert the package's rows; returns counts per table. Nothing is stored on error."""
    tables, signals = read_package(source)
    for model, what in ((Subject, "subjects"), (StudySession, "sessions"),
                        (ModelVersion, "models")):
        if db.scalar(select(func.count()).select_from(model)):
            raise ImportError_("invalid", f"the database is not empty (it has {what}); import needs an "
                               "empty database")
    # people
    person: dict[str, int] = {}
    for p in sorted(tables["people"], key=lambda r: r["person"]):
        name = p["person"]
        if db.scalar(select(User.id).where(User.username == name)):
            name = f"{name}-imported"
        u = User(username=name, role=p["role"] or "therapist", active=False,
                 display_name=f"Imported {p['person']}",
                 password_hash=hash_password(secrets.token_urlsafe(24)),
                 person_number=_free_number(db, p["person"]))
        db.add(u)
        db.flush()
        person[p["person"]] = u.id
    username = {code: existing(db, User, uid).username for code, uid in person.items()}
    subj_id: dict[str, int] = {}
    for s in tables["subjects"]:
        ipg = {k: s[f"ipg_{k}"] for k in SETTING_KEYS}
        row = Subject(code=s["subject"], height_cm=round(s["height_m"] * 100.0, 6),
                      weight_kg=s["mass_kg"], age_years=s["age_y"], sex=s["sex"],
                      safety_bounds=s["safety_bounds"] or {},
                      physiological_settings=ipg if any(v is not None for v in ipg.values())
                      else None, created_at=_when(s["created_at"]))
        db.add(row)
        db.flush()
        subj_id[s["subject"]] = row.id
    sess_id: dict[int, int] = {}
    for s in tables["sessions"]:
        if s["subject"] not in subj_id:
            raise ImportError_("invalid", f"session {s['session']}: unknown subject {s['subject']!r}")
        visit_row = StudySession(subject_id=subj_id[s["subject"]], kind=s["kind"], status=s["status"],
                           operator_id=person.get(s["operator"]) if s["operator"] else None,
                           protocol=s["protocol"], ipg_settings=s["ipg_settings"],
                           fixed_settings=s["fixed_settings"] or {},
                           hardware_notes=s["hardware_notes"] or "", source=s["source"],
                           started_at=_when(s["started_at"]), ended_at=_when(s["ended_at"]))
        db.add(visit_row)
        db.flush()
        sess_id[s["session"]] = visit_row.id
    feats: dict[int, dict[str, dict[str, dict[str, float]]]] = {}
    for f in tables["features"]:
        feats.setdefault(f["condition"], {}).setdefault(f["leg"], {})[f["phase"]] = {
            n: f[n] for n in FEATURE_NAMES}
    cond_id: dict[int, int] = {}
    n_signals = 0
    for c in tables["conditions"]:
        settings = {k: c[k] for k in (*SETTING_KEYS, *FIXED_KEYS) if c[k] is not None}
        cond_row = Condition(session_id=sess_id[c["session"]], index=c["index"], settings=settings,
                        protocol_set=c["set_index"], label=_condition_label(c), plan=c["plan"],
                        created_at=_when(c["created_at"]), started_at=_when(c["started_at"]),
                        steady_at=_when(c["steady_at"]), ended_at=_when(c["ended_at"]))
        db.add(cond_row)
        db.flush()
        cond_id[c["condition"]] = cond_row.id
        if c["recording_source"] is None:
            continue
        features = None
        if c["condition"] in feats:
            legs = feats[c["condition"]]
            mean = {p: {n: float(np.mean([legs["left"][p][n], legs["right"][p][n]]))
                        for n in FEATURE_NAMES} for p in PHASE_CODES}
            features = {"names": list(FEATURE_NAMES), "phases": list(PHASE_CODES), "mean": mean,
                        "per_leg": legs, "n_cycles": {"left": c["n_cycles_left"],
                                                      "right": c["n_cycles_right"]},
                        "skip_s": c["skip_s"]}
        text = signals.get(signal_path(c["condition"]))
        if text is not None:
            enc = encode_recording(read_signal_csv(text, c["sample_rate"]))
            if enc.sha256 != c["sha256"]:
                raise ImportError_("invalid", f"condition {c['condition']}: signal file does not match its "
                                   "SHA-256")
            data, n_samples, channels = enc.data, enc.n_samples, enc.channels
            n_signals += 1
        else:
            data, n_samples, channels = zlib.compress(b""), c["n_samples"], c["channels"]
        db.add(Recording(condition_id=cond_row.id, source=c["recording_source"],
                         sample_rate=c["sample_rate"], n_samples=n_samples, channels=channels,
                         data=data, sha256=c["sha256"], features=features))
    for r in tables["ratings"]:
        db.add(Rating(condition_id=cond_id[r["condition"]], rater_id=person[r["rater"]],
                      phase=r["phase"], value=r["rating"], version=r["version"] or 1))
    model_id: dict[int, int] = {}
    inv_sess = dict(sess_id)
    for m in tables["models"]:
        snap = map_raters(dict(m["training_snapshot"] or {}), username, None)
        if "sessions" in snap:
            snap["sessions"] = [inv_sess[n] for n in snap["sessions"] if n in inv_sess]
        model_row = ModelVersion(version=m["model_version"], status=m["status"], active=m["active"],
                           strategy=m["strategy"], hyperparameters=m["hyperparameters"] or {},
                           training_snapshot=snap,
                           parameters=map_raters(m["parameters"], username, None),
                           metrics=map_raters(m["metrics"], username, None), error=m["error"],
                           created_at=_when(m["created_at"]),
                           activated_at=_when(m["activated_at"]))
        db.add(model_row)
        db.flush()
        model_id[m["model_version"]] = model_row.id
    trial_id: dict[int, int] = {}
    for t in tables["trials"]:
        init = {k: t[f"initial_{k}"] for k in SETTING_KEYS}
        trial_row = Trial(session_id=sess_id[t["session"]], model_id=model_id.get(t["model_version"]),
                    strategy=t["strategy"], device=t["device"], scenario=t["scenario"],
                    speedup=t["speedup"], state=t["state"], initial_settings=init,
                    current_settings=dict(init), locked=t["locked"] or [], outcome=t["outcome"],
                    started_at=_when(t["started_at"]), finished_at=_when(t["finished_at"]))
        db.add(trial_row)
        db.flush()
        trial_id[t["trial"]] = trial_row.id
    for s in tables["trial_steps"]:
        trial = existing(db, Trial, trial_id[s["trial"]])
        db.add(TrialStep(
            trial_id=trial.id, index=s["index"], condition_id=cond_id.get(s["condition"]),
            model_id=model_id.get(s["model_version"]), strategy=s["strategy"],
            recommendation=s["recommendation"], algorithm_stop=bool(s["algorithm_stop"]),
            response=s["response"], response_reason=s["response_reason"],
            response_user_id=person.get(s["responder"]) if s["responder"] else None,
            response_at=_when(s["response_at"]), applied_settings=s["applied_settings"],
            applied_change=s["applied_change"], applied_at=_when(s["applied_at"]),
            ratings_sum=s["ratings_sum"],
            therapist_physiological=bool(s["therapist_physiological"])))
        if s["applied_settings"]:
            trial.current_settings = dict(s["applied_settings"])
    db.flush()
    counts = {t: len(tables[t]) for t in TABLE_ORDER}
    counts["signals"] = n_signals
    audit.record(db, actor, "study.import", "study", None, None, counts)
    return counts
