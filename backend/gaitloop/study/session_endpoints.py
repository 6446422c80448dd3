"""Study sessions, their conditions and the guided Table VIII protocol."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Query
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.db.base import utcnow
from gaitloop.db.models import Condition, StudySession
from gaitloop.study import sessions as session_service
from gaitloop.study.session_schemas import (
    ConditionIn,
    ConditionOut,
    ProtocolOut,
    SessionIn,
    SessionOut,
    SessionPatch,
    TimerIn,
    TimerOut,
)
from gaitloop.study.subject_endpoints import get_subject_or_404
from gaitloop.web.deps import get_db
from gaitloop.web.lookup import get_or_404
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, tags=["sessions"])
writer = require_roles("therapist", "clinician")
reader = require_roles("therapist", "clinician", read=True)


def get_session_or_404(db: Session, session_id: int) -> StudySession:
    return get_or_404(db, StudySession, session_id, "session")


def get_condition_or_404(db: Session, condition_id: int) -> Condition:
    return get_or_404(db, Condition, condition_id, "condition")


def condition_out(c: Condition, has_recording: bool) -> ConditionOut:
    return ConditionOut(id=c.id, session_id=c.session_id, index=c.index, settings=c.settings,
                        protocol_set=c.protocol_set, label=c.label, plan=c.plan,
                        has_recording=has_recording, created_at=c.created_at)


def session_out(db: Session, s: StudySession, with_conditions: bool = False) -> SessionOut:
    conditions = None
    if with_conditions:
        rows = session_service.conditions_of(db, s.id)
        recorded = session_service.recorded_conditions(db, [c.id for c in rows])
        conditions = [condition_out(c, c.id in recorded) for c in rows]
    return SessionOut(
        id=s.id, subject_id=s.subject_id, kind=s.kind, status=s.status,
        operator_id=s.operator_id, protocol=s.protocol, ipg_settings=s.ipg_settings,
        fixed_settings=s.fixed_settings or {}, hardware_notes=s.hardware_notes,
        source=s.source, started_at=s.started_at, ended_at=s.ended_at, conditions=conditions,
    )


@router.post("/sessions", response_model=SessionOut, status_code=201, summary="Open a session")
def create_session(body: SessionIn, principal: Principal = Depends(writer),
                   db: Session = Depends(get_db, scope="function")) -> SessionOut:
    """Open a session for a subject; ``protocol: "table8"`` (the paper's Table VIII) or
    ``"multi_deviation"`` (seeded by ``seed`` and the subject code) plans its 32 conditions."""
    subject = get_subject_or_404(db, body.subject_id)
    s = session_service.create_session(
        db, principal, subject, kind=body.kind, protocol=body.protocol,
        ipg_settings=body.ipg_settings, fixed_settings=body.fixed_settings,
        hardware_notes=body.hardware_notes, seed=body.seed,
    )
    return session_out(db, s, with_conditions=True)


@router.get("/sessions", response_model=list[SessionOut], summary="List sessions, newest first")
def list_sessions(
    subject_id: int | None = None,
    kind: str | None = Query(None, pattern="^(data_collection|closed_loop)$"),
    limit: int = Query(100, ge=1, le=1000),
    offset: int = Query(0, ge=0),
    _: Principal = Depends(reader),
    db: Session = Depends(get_db, scope="function"),
) -> list[SessionOut]:
    return [session_out(db, s)
            for s in session_service.list_sessions(db, subject_id, kind, limit, offset)]


@router.get("/sessions/{session_id}", response_model=SessionOut, summary="One session")
def get_session(session_id: int, _: Principal = Depends(reader),
                db: Session = Depends(get_db, scope="function")) -> SessionOut:
    return session_out(db, get_session_or_404(db, session_id), with_conditions=True)


@router.patch("/sessions/{session_id}", response_model=SessionOut,
               summary="Finish or abort a session; edit hardware notes")
def patch_session(session_id: int, body: SessionPatch, principal: Principal = Depends(writer),
                  db: Session = Depends(get_db, scope="function")) -> SessionOut:
    s = get_session_or_404(db, session_id)
    session_service.update_session(db, principal, s, **body.model_dump(exclude_unset=True))
    return session_out(db, s)


@router.post("/sessions/{session_id}/conditions", response_model=ConditionOut, status_code=201,
             summary="Add a condition (settings validated)")
def add_condition(session_id: int, body: ConditionIn, principal: Principal = Depends(writer),
                  db: Session = Depends(get_db, scope="function")) -> ConditionOut:
    """Validated against device range, grid and the subject's safety bounds."""
    s = get_session_or_404(db, session_id)
    cond = session_service.add_condition(db, principal, s, body.settings, body.label)
    return condition_out(cond, False)


@router.get("/conditions/{condition_id}", response_model=ConditionOut, summary="One condition")
def get_condition(condition_id: int, _: Principal = Depends(reader),
                  db: Session = Depends(get_db, scope="function")) -> ConditionOut:
    c = get_condition_or_404(db, condition_id)
    return condition_out(c, bool(session_service.recorded_conditions(db, [c.id])))


@router.get("/sessions/{session_id}/protocol", response_model=ProtocolOut,
            summary="Walk through the protocol: the sets and the current one")
def get_protocol(session_id: int, principal: Principal = Depends(reader),
                 db: Session = Depends(get_db, scope="function")) -> dict[str, Any]:
    """The planned sets with targets; ``current`` is the first set the caller has not rated in
    all four phases (for callers who do not rate: the first set nobody has rated completely)."""
    return session_service.protocol_view(db, principal, get_session_or_404(db, session_id))


@router.post("/conditions/{condition_id}/timer", response_model=TimerOut,
             summary="A set's walk starts, or its rating window opens, now (server clock)")
def mark_timer(condition_id: int, body: TimerIn, principal: Principal = Depends(writer),
               db: Session = Depends(get_db, scope="function")) -> TimerOut:
    """What a reload or another tablet needs to resume the set's timer; audited."""
    c = get_condition_or_404(db, condition_id)
    session_service.mark_timer(db, principal, c, body.phase)
    return TimerOut(condition_id=c.id, started_at=session_service.iso(c.started_at),
                    steady_at=session_service.iso(c.steady_at), now=utcnow().isoformat())
