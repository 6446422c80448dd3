"""The export's table builders: the rows a study filter selects, in the export's vocabulary.

:func:`collect` reads the database once and returns :class:`ExportTables` — typed rows per table
of :data:`~gaitloop.formats.table_schemas.TABLES` (None = missing). Identifiers are
pseudonymous: subjects by their code, people by ``P01…`` codes
(:func:`gaitloop.exports.study_tables.person_codes`), sessions, conditions and trials by export-local
numbers 1, 2, … in database order, model versions by their version number; usernames in
training snapshots and model metadata become person codes (:func:`map_raters`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, defer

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
from gaitloop.exports.study_tables import StudyFilter, person_codes
from gaitloop.formats.table_schemas import FIXED_KEYS, PHASE_CODES

__all__ = ["ExportTables", "collect", "map_raters"]


@dataclass
class ExportTables:
    """Typed rows per table (None = missing), and what produced them."""

    rows: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    filter: dict[str, Any] = field(default_factory=dict)
    # export condition number → database recording (for signal files)
    recordings: dict[int, int] = field(default_factory=dict)


def _dt(v: datetime | None) -> str | None:
    if v is None:
        return None
    if v.tzinfo is None:
        v = v.replace(tzinfo=UTC)
    return v.astimezone(UTC).isoformat()


def map_raters(obj: Any, mapping: dict[str, str], default: str | None = "unknown") -> Any:
    """Replace the names in every ``"raters"`` list (snapshots, model metadata) via ``mapping``.

    Used with username → person code on export and code → username on import."""
    if isinstance(obj, dict):
        return {k: ([mapping.get(r, default if default is not None else r) for r in v]
                    if k == "raters" and isinstance(v, list) else map_raters(v, mapping, default))
                for k, v in obj.items()}
    if isinstance(obj, list):
        return [map_raters(v, mapping, default) for v in obj]
    return obj


def _pseudonymise_snapshot(snap: dict[str, Any] | None, sessions: dict[int, int],
                           by_username: dict[str, str]) -> dict[str, Any]:
    s = map_raters(dict(snap or {}), by_username)
    if "sessions" in s:
        s["sessions"] = sorted(sessions[i] for i in s["sessions"] if i in sessions)
    if "raters" in s:
        s["raters"] = sorted(s["raters"])
    return s


def collect(db: Session, flt: StudyFilter | None = None) -> ExportTables:
    """Everything the filter selects, as typed rows in the export's vocabulary."""
    flt = flt or StudyFilter()
    codes = person_codes(db)
    q = (select(StudySession, Subject).join(Subject, Subject.id == StudySession.subject_id)
         .order_by(StudySession.id))
    visits = db.execute(flt.apply(q)).all()
    sess_no = {v.id: n + 1 for n, (v, _) in enumerate(visits)}
    subj_q = select(Subject).order_by(Subject.code)
    if flt.subjects:
        subj_q = subj_q.where(Subject.code.in_(flt.subjects))
    restricted = flt.date_from or flt.date_to or flt.kind
    with_sessions = {s.id for _, s in visits}
    subjects = [s for s in db.scalars(subj_q) if not restricted or s.id in with_sessions]
    out = ExportTables(filter=flt.to_dict())
    R = out.rows
    R["subjects"] = [{
        "subject": s.code, "height_m": s.height_cm / 100.0, "mass_kg": s.weight_kg,
        "age_y": s.age_years, "sex": s.sex,
        **{f"ipg_{k}": (s.physiological_settings or {}).get(k) for k in SETTING_KEYS},
        "safety_bounds": s.safety_bounds or {}, "created_at": _dt(s.created_at),
    } for s in subjects]
    R["sessions"] = [{
        "session": sess_no[v.id], "subject": subj.code, "kind": v.kind, "status": v.status,
        "protocol": v.protocol, "source": v.source, "operator": codes.get(v.operator_id),
        "ipg_settings": v.ipg_settings, "fixed_settings": v.fixed_settings or {},
        "hardware_notes": v.hardware_notes, "started_at": _dt(v.started_at),
        "ended_at": _dt(v.ended_at),
    } for v, subj in visits]
    conds = list(db.scalars(select(Condition).where(Condition.session_id.in_(list(sess_no)))
                            .order_by(Condition.id))) if sess_no else []
    cond_no = {c.id: n + 1 for n, c in enumerate(conds)}
    # the samples are read per signal file (export_package.write_zip), not here
    recs = {r.condition_id: r for r in db.scalars(select(Recording).options(
        defer(Recording.data)).where(Recording.condition_id.in_(list(cond_no))))} \
        if cond_no else {}
    sess_subject = {v.id: subj.code for v, subj in visits}
    R["conditions"], R["features"], R["ratings"] = [], [], []
    for c in conds:
        rec = recs.get(c.id)
        feats = rec.features if rec is not None else None
        plan = c.plan or {}
        R["conditions"].append({
            "condition": cond_no[c.id], "subject": sess_subject[c.session_id],
            "set_index": c.protocol_set, "set_group": plan.get("group") or c.label,
            **{k: c.settings.get(k) for k in SETTING_KEYS},
            **{k: c.settings.get(k) for k in FIXED_KEYS},
            "ground_truth_index": plan.get("ground_truth_index"),
            "lgps_deg": plan.get("lgps_deg"),
            "session": sess_no[c.session_id], "index": c.index, "plan": c.plan,
            "created_at": _dt(c.created_at), "started_at": _dt(c.started_at),
            "steady_at": _dt(c.steady_at), "ended_at": _dt(c.ended_at),
            "recording_source": rec.source if rec else None,
            "sample_rate": rec.sample_rate if rec else None,
            "n_samples": rec.n_samples if rec else None,
            "channels": list(rec.channels) if rec else None,
            "sha256": rec.sha256 if rec else None,
            "n_cycles_left": (feats or {}).get("n_cycles", {}).get("left"),
            "n_cycles_right": (feats or {}).get("n_cycles", {}).get("right"),
            "skip_s": (feats or {}).get("skip_s"),
        })
        if rec is not None:
            out.recordings[cond_no[c.id]] = rec.id
        if feats:
            for leg in ("left", "right"):
                for p in PHASE_CODES:
                    vals = feats["per_leg"][leg][p]
                    R["features"].append({"condition": cond_no[c.id], "leg": leg, "phase": p,
                                          **{n: vals[n] for n in FEATURE_NAMES}})
    if cond_no:
        order = {p: i for i, p in enumerate(PHASE_CODES)}
        rows = db.execute(select(Rating).where(Rating.condition_id.in_(list(cond_no)))).scalars()
        R["ratings"] = sorted(({
            "condition": cond_no[r.condition_id], "rater": codes[r.rater_id], "phase": r.phase,
            "rating": r.value, "version": r.version} for r in rows),
            key=lambda r: (r["condition"], r["rater"], order[r["phase"]]))
    users = dict(db.execute(select(User.id, User.username)).all())
    roles = dict(db.execute(select(User.id, User.role)).all())
    by_username = {users[uid]: code for uid, code in codes.items() if uid in users}
    models = list(db.scalars(select(ModelVersion).order_by(ModelVersion.version)))
    version_of: dict[int | None, int] = {m.id: m.version for m in models}
    R["models"] = [{
        "model_version": m.version, "status": m.status, "active": bool(m.active),
        "strategy": m.strategy, "hyperparameters": m.hyperparameters or {},
        "training_snapshot": _pseudonymise_snapshot(m.training_snapshot, sess_no, by_username),
        "parameters": map_raters(m.parameters, by_username),
        "metrics": map_raters(m.metrics, by_username), "error": m.error,
        "created_at": _dt(m.created_at), "activated_at": _dt(m.activated_at),
    } for m in models]
    trials = list(db.scalars(select(Trial).where(Trial.session_id.in_(list(sess_no)))
                             .order_by(Trial.id))) if sess_no else []
    trial_no = {t.id: n + 1 for n, t in enumerate(trials)}
    R["trials"] = [{
        "trial": trial_no[t.id], "session": sess_no[t.session_id],
        "subject": sess_subject[t.session_id], "model_version": version_of.get(t.model_id),
        "strategy": t.strategy, "device": t.device, "scenario": t.scenario,
        "speedup": t.speedup, "state": t.state, "locked": list(t.locked or []),
        **{f"initial_{k}": t.initial_settings.get(k) for k in SETTING_KEYS},
        "outcome": t.outcome, "started_at": _dt(t.started_at),
        "finished_at": _dt(t.finished_at),
    } for t in trials]
    R["trial_steps"] = []
    if trial_no:
        for s in db.scalars(select(TrialStep).where(TrialStep.trial_id.in_(list(trial_no)))
                            .order_by(TrialStep.trial_id, TrialStep.index)):
            proposal = s.recommendation or {}
            stop = bool(proposal.get("stop")) if proposal else None
            changes = (s.applied_change or {}).get("changes") or {}
            first = next((k for k in SETTING_KEYS if k in changes), None)
            R["trial_steps"].append({
                "trial": trial_no[s.trial_id], "index": s.index,
                "condition": cond_no.get(s.condition_id) if s.condition_id else None, "model_version": version_of.get(
                    s.model_id), "strategy": s.strategy,
                "rec_setting": None if stop or not proposal else proposal.get("setting"),
                "rec_direction": None if stop or not proposal else proposal.get("direction"),
                "rec_from": None if stop or not proposal else proposal.get("from"),
                "rec_to": None if stop or not proposal else proposal.get("to"),
                "rec_stop": stop, "recommendation": s.recommendation,
                "algorithm_stop": bool(s.algorithm_stop), "response": s.response,
                "response_reason": s.response_reason,
                "responder": codes.get(s.response_user_id) if s.response_user_id else None,
                "response_at": _dt(s.response_at),
                "applied_source": (s.applied_change or {}).get("source"),
                "applied_setting": first,
                "applied_from": changes[first]["from"] if first else None,
                "applied_to": changes[first]["to"] if first else None,
                "applied_change": s.applied_change, "applied_settings": s.applied_settings,
                "applied_at": _dt(s.applied_at), "ratings_sum": s.ratings_sum,
                "therapist_physiological": bool(s.therapist_physiological),
            })
    R["people"] = [{"person": code, "role": roles.get(uid)}
                   for uid, code in sorted(codes.items(), key=lambda kv: kv[1])]
    return out
