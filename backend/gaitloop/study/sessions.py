"""Study sessions and their conditions (one setting combination walked each).

Every condition stores all nine settings: the seven adapted ones, validated against the device
range, the grid and the subject's safety bounds, plus the fixed guidance force and pelvic
displacement (the session's values, default 100 % and 0 cm, paper §IV).
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import datetime
from typing import Any, Protocol

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from gaitloop.accounts.sign_in import aware
from gaitloop.core.settings import FIXED_DEFAULTS, FIXED_SETTINGS, SettingsError, setting, validate
from gaitloop.db.base import utcnow
from gaitloop.db.models import Condition, Recording, StudySession, Subject, Trial
from gaitloop.errors import DomainError
from gaitloop.runtime.audit import Actor, record
from gaitloop.study import ratings
from gaitloop.study.protocol_plans import BWS_BASIS, PROTOCOLS, deviation_label, plan_protocol
from gaitloop.study.subjects import bounds_of

__all__ = [
    "TIMER_PHASES",
    "SessionError",
    "add_condition",
    "check_fixed",
    "condition_snapshot",
    "conditions_of",
    "create_session",
    "iso",
    "list_sessions",
    "mark_timer",
    "protocol_view",
    "recorded_conditions",
    "session_snapshot",
    "trial_of",
    "update_session",
]

FIXED_KEYS = tuple(s.key for s in FIXED_SETTINGS)


class SessionError(DomainError):
    """Bad session or condition input, naming the field."""


def check_fixed(values: Mapping[str, Any] | None) -> dict[str, float]:
    """Guidance force and pelvic displacement, defaults filled in, range and grid checked."""
    out = dict(FIXED_DEFAULTS)
    for key, value in (values or {}).items():
        if key not in FIXED_KEYS:
            raise SessionError("invalid",
                               f"{key!r} is not a fixed setting ({', '.join(FIXED_KEYS)})",
                               f"fixed_settings.{key}")
        spec = setting(key)
        v = float(value)
        if not spec.at_resolution(v):
            raise SessionError(
                "invalid",
                f"{key}: {v:g} {spec.unit} is not a device value ({spec.resolution_text()}, "
                f"range {spec.lo:g}–{spec.hi:g})", f"fixed_settings.{key}")
        out[key] = v
    return out


def _settings_error(exc: SettingsError, prefix: str) -> SessionError:
    return SessionError("invalid", str(exc), f"{prefix}.{exc.field}" if exc.field else prefix)


def session_snapshot(s: StudySession) -> dict[str, Any]:
    return {"subject_id": s.subject_id, "kind": s.kind, "status": s.status,
            "protocol": s.protocol, "ipg_settings": s.ipg_settings,
            "fixed_settings": s.fixed_settings, "hardware_notes": s.hardware_notes}


def condition_snapshot(c: Condition) -> dict[str, Any]:
    return {"session_id": c.session_id, "index": c.index, "settings": c.settings,
            "protocol_set": c.protocol_set, "label": c.label}


def create_session(
    db: Session,
    actor: Actor,
    subject: Subject,
    *,
    kind: str,
    protocol: str | None = None,
    ipg_settings: Mapping[str, float] | None = None,
    fixed_settings: Mapping[str, float] | None = None,
    hardware_notes: str = "",
    seed: int | None = None,
) -> StudySession:
    """Open a session; with ``protocol`` (``"table8"`` or ``"multi_deviation"``) its 32 planned
    conditions are created too.

    The protocol is planned relative to ``ipg_settings`` or, when not given, the subject's
    stored physiological settings (one of the two is required). ``seed`` (multi_deviation only,
    default 0) seeds the design together with the subject code, so the plan is reproducible.
    """
    fixed = check_fixed(fixed_settings)
    bounds = bounds_of(subject)
    ipg = None
    if ipg_settings is not None:
        try:
            ipg = validate(ipg_settings, bounds)
        except SettingsError as exc:
            raise _settings_error(exc, "ipg_settings") from None
    if protocol is not None:
        if protocol not in PROTOCOLS:
            raise SessionError("invalid",
                               f"unknown protocol {protocol!r}; known: {', '.join(PROTOCOLS)}",
                               "protocol")
        if kind != "data_collection":
            raise SessionError("invalid", "a protocol belongs to a data_collection session",
                               "protocol")
        if seed is not None and protocol != "multi_deviation":
            raise SessionError("invalid", "seed applies to the multi_deviation protocol only",
                               "seed")
        ipg = ipg or subject.physiological_settings
        if ipg is None:
            raise SessionError("invalid",
                               "the protocol is relative to the IPG: give ipg_settings or store "
                               "the subject's physiological_settings first", "ipg_settings")
    session = StudySession(
        subject_id=subject.id, kind=kind, operator_id=actor.user_id, protocol=protocol,
        ipg_settings=ipg, fixed_settings=fixed, hardware_notes=hardware_notes,
    )
    db.add(session)
    db.flush()
    record(db, actor, "session.create", "session", session.id, after=session_snapshot(session))
    if protocol is not None and ipg is not None:
        plan = plan_protocol(protocol, ipg, subject.weight_kg, bounds, code=subject.code,
                             seed=seed)
        for planned in plan:
            cond = Condition(
                session_id=session.id, index=planned.number,
                settings={**planned.settings, **fixed}, protocol_set=planned.number,
                label=deviation_label(planned.number, planned.deviation), plan=planned.plan_json(),
            )
            db.add(cond)
        db.flush()
        record(db, actor, "session.plan", "session", session.id,
               after={"protocol": protocol, "conditions": len(plan), "ipg_settings": ipg,
                      **({"seed": seed or 0} if protocol == "multi_deviation" else {})})
    return session


def trial_of(db: Session, session_id: int) -> Trial | None:
    """The live trial that runs in session ``session_id``, if any (a trial owns its session)."""
    return db.scalar(select(Trial).where(Trial.session_id == session_id))


def add_condition(
    db: Session,
    actor: Actor,
    session: StudySession,
    settings: Mapping[str, float],
    label: str = "",
) -> Condition:
    """Append a condition with validated settings (fixed ones default to the session's).

    A trial's session takes none: its conditions are the trial's steps (409)."""
    if session.status != "open":
        raise SessionError("conflict", f"session {session.id} is {session.status}", "session_id",
                           status=409)
    trial = trial_of(db, session.id)
    if trial is not None:
        raise SessionError("conflict",
                           f"session {session.id} belongs to trial {trial.id}: its conditions "
                           "are the trial's steps, which the trial adds itself", "session_id",
                           status=409)
    subject = db.get(Subject, session.subject_id)
    assert subject is not None
    values = {**(session.fixed_settings or FIXED_DEFAULTS), **settings}
    try:
        checked = validate(values, bounds_of(subject))
    except SettingsError as exc:
        raise _settings_error(exc, "settings") from None
    next_index = (db.scalar(
        select(func.max(Condition.index)).where(Condition.session_id == session.id)
    ) or 0) + 1
    cond = Condition(session_id=session.id, index=next_index, settings=checked, label=label)
    db.add(cond)
    db.flush()
    record(db, actor, "condition.create", "condition", cond.id, after=condition_snapshot(cond))
    return cond


TIMER_PHASES = ("transient", "rating")


def mark_timer(db: Session, actor: Actor, condition: Condition, phase: str) -> Condition:
    """Record when a set's walk started (``transient``: ``started_at`` now, a restart clears
    ``steady_at``) or its rating window opened (``rating``: ``steady_at`` now), in the server's
    clock, so another tablet or a reload resumes the set's timer where it stands.

    Raises SessionError: an unknown phase (422), a closed session or a trial's step (409).
    """
    if phase not in TIMER_PHASES:
        raise SessionError("invalid", f"phase must be {' or '.join(TIMER_PHASES)}", "phase")
    session = db.get(StudySession, condition.session_id)
    assert session is not None
    if session.status != "open":
        raise SessionError("conflict", f"session {session.id} is {session.status}", "condition_id",
                           status=409)
    if trial_of(db, session.id) is not None:
        raise SessionError("conflict",
                           f"condition {condition.id} is a trial step; the trial times it",
                           "condition_id", status=409)
    before = {"started_at": condition.started_at, "steady_at": condition.steady_at}
    now = utcnow()
    if phase == "transient":
        condition.started_at, condition.steady_at = now, None
    else:
        condition.started_at = condition.started_at or now
        condition.steady_at = now
    db.flush()
    record(db, actor, "condition.timer", "condition", condition.id, before=before,
           after={"phase": phase, "started_at": condition.started_at,
                  "steady_at": condition.steady_at})
    return condition


def update_session(
    db: Session,
    actor: Actor,
    session: StudySession,
    *,
    status: str | None = None,
    hardware_notes: str | None = None,
) -> StudySession:
    """Finish or abort an open session (then it takes no conditions or ratings) or edit notes."""
    before = session_snapshot(session)
    trial = trial_of(db, session.id) if status is not None else None
    if trial is not None and trial.state == "running" and status != session.status:
        raise SessionError("conflict",
                           f"session {session.id} runs live trial {trial.id}: finish or abort the "
                           "trial, which ends its session", "status", status=409)
    if status is not None and status != session.status:
        if session.status != "open":
            raise SessionError("conflict", f"session {session.id} is {session.status} already",
                               "status", status=409)
        if status not in ("finished", "aborted"):
            raise SessionError("invalid", "status can change from open to finished or aborted",
                               "status")
        session.status = status
        session.ended_at = utcnow()
    if hardware_notes is not None:
        session.hardware_notes = hardware_notes
    after = session_snapshot(session)
    if after != before:
        db.flush()
        record(db, actor, "session.update", "session", session.id, before=before, after=after)
    return session


def conditions_of(db: Session, session_id: int) -> list[Condition]:
    return list(db.scalars(
        select(Condition).where(Condition.session_id == session_id).order_by(Condition.index)
    ))


def list_sessions(db: Session, subject_id: int | None = None, kind: str | None = None,
                  limit: int = 100, offset: int = 0) -> list[StudySession]:
    """Sessions newest first, of one subject and/or one kind."""
    q = select(StudySession).order_by(StudySession.id.desc()).limit(limit).offset(offset)
    if subject_id is not None:
        q = q.where(StudySession.subject_id == subject_id)
    if kind is not None:
        q = q.where(StudySession.kind == kind)
    return list(db.scalars(q))


def recorded_conditions(db: Session, ids: list[int]) -> set[int]:
    """Those of the conditions ``ids`` that have a recording."""
    if not ids:
        return set()
    return set(db.scalars(select(Recording.condition_id).where(Recording.condition_id.in_(ids))))


def iso(when: datetime | None) -> str | None:
    """A stored time as ISO 8601 in UTC (SQLite hands times back without a zone)."""
    return None if when is None else aware(when).isoformat()


class Rater(Actor, Protocol):
    @property
    def role(self) -> str: ...


def protocol_view(db: Session, caller: Rater, session: StudySession) -> dict[str, Any]:
    """The session's protocol as the caller walks it (``GET /sessions/{id}/protocol``): the
    planned sets with targets; ``current`` is the first set the caller has not rated in all four
    phases (for callers who do not rate: the first set nobody has rated completely).

    Raises SessionError 404 when the session has no protocol.
    """
    if session.protocol is None:
        raise SessionError("not_found", f"session {session.id} has no protocol", "session_id",
                           status=404)
    rows = [c for c in conditions_of(db, session.id) if c.protocol_set is not None]
    ids = [c.id for c in rows]
    recorded = recorded_conditions(db, ids)
    mine = ratings.phases_rated(db, ids, caller.user_id or -1)
    is_rater = caller.role == "therapist"
    by_anyone = set() if is_rater else ratings.rated_by_anyone(db, ids)
    codes = ratings.PHASE_CODES
    by_target: dict[tuple[tuple[str, float], ...], list[int]] = {}
    for c in rows:
        by_target.setdefault(tuple(sorted(c.settings.items())), []).append(c.protocol_set or 0)
    sets = []
    for c in rows:
        plan = c.plan or {}
        twins = by_target[tuple(sorted(c.settings.items()))]
        sets.append({
            "condition_id": c.id, "set": c.protocol_set or 0, "group": plan.get("group", ""),
            "label": c.label, "target": c.settings, "requested": plan.get("requested", {}),
            "adjusted": plan.get("adjusted", []), "clipped": bool(plan.get("clipped")),
            "no_change": bool(plan.get("no_change")), "has_recording": c.id in recorded,
            "same_target_as": [n for n in twins if n != c.protocol_set],
            "phases_rated": [p for p in codes if p in mine[c.id]],
            "complete": mine[c.id] >= set(codes) if is_rater else c.id in by_anyone,
            "started_at": iso(c.started_at), "steady_at": iso(c.steady_at),
        })
    return {"session_id": session.id, "protocol": session.protocol, "bws_basis": BWS_BASIS,
            "total": len(sets), "done": sum(x["complete"] for x in sets),
            "current": next((x for x in sets if not x["complete"]), None), "sets": sets,
            "now": utcnow().isoformat()}
