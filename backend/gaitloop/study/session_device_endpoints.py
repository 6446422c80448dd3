"""The virtual patient of a data-collection session (live joint angles + recordings)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Request
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.db.hooks import on_commit
from gaitloop.db.models import Condition, StudySession
from gaitloop.runtime import audit
from gaitloop.study.session_walker import session_stream
from gaitloop.web.deps import get_db
from gaitloop.web.errors import APIError
from gaitloop.web.routing import TransactionRoute
from gaitloop.web.sse import StreamTicket, admit_stream, event_stream_response

router = APIRouter(route_class=TransactionRoute, prefix="/sessions", tags=["sessions"])
_walk = require_roles("therapist", "clinician")
_read = require_roles("therapist", "clinician", read=True)


class WalkIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    condition_id: int
    speedup: float = Field(1.0, ge=0.1, le=200, description="× real time")


def _session(db: Session, session_id: int) -> StudySession:
    visit = db.get(StudySession, session_id)
    if visit is None:
        raise APIError(404, "not_found", f"session {session_id} not found")
    return visit


@router.post("/{session_id}/virtual-device", status_code=202,
             summary="Walk a condition on the virtual Lokomat (live signals, then its recording)")
def walk(session_id: int, body: WalkIn, request: Request,
         db: Session = Depends(get_db, scope="function"),
         who: Principal = Depends(_walk)) -> dict[str, Any]:
    visit = _session(db, session_id)
    if visit.kind != "data_collection" or visit.status != "open":
        raise APIError(409, "not_open", "only an open data-collection session can be walked")
    cond = db.get(Condition, body.condition_id)
    if cond is None or cond.session_id != session_id:
        raise APIError(404, "not_found", f"condition {body.condition_id} is not in this session",
                       "condition_id")
    audit.record(db, who, "session.virtual_walk", "session", session_id, None,
                 {"condition_id": cond.id, "speedup": body.speedup})
    walkers = request.app.state.session_walkers
    on_commit(db, lambda: walkers.walk(session_id, cond.id, body.speedup))
    return {"session_id": session_id, "condition_id": cond.id, "speedup": body.speedup,
            "walking": True}


@router.delete("/{session_id}/virtual-device", status_code=204, summary="Stop the virtual walk")
def stop(session_id: int, request: Request, db: Session = Depends(get_db, scope="function"),
         who: Principal = Depends(_walk)) -> None:
    _session(db, session_id)
    request.app.state.session_walkers.stop(session_id)
    audit.record(db, who, "session.virtual_stop", "session", session_id)


@router.get("/{session_id}/events",
            summary="Live session events (SSE): measurement, recording_stored")
def session_events(session_id: int, request: Request,
                   ticket: StreamTicket = Depends(admit_stream, scope="function"),
                   db: Session = Depends(get_db, scope="function"),
                   _: Principal = Depends(_read)):  # type: ignore[no-untyped-def]
    _session(db, session_id)
    walkers = request.app.state.session_walkers

    def state(_s: Session) -> dict[str, Any]:
        return {"session_id": session_id, "walking_condition_id": walkers.walking(session_id)}

    return event_stream_response(request, session_stream(session_id), state, request_session=db,
                                 ticket=ticket)
