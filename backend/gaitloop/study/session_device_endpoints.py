"""The virtual patient of a data-collection session (live joint angles + recordings)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Request, Response
from sqlalchemy.orm import Session
from sse_starlette import EventSourceResponse

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.study import session_walker as walker_service
from gaitloop.study.session_schemas import WalkIn, WalkOut
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute
from gaitloop.web.sse import StreamTicket, admit_stream, event_stream_response, stream_responses

router = APIRouter(route_class=TransactionRoute, prefix="/sessions", tags=["sessions"])
_walk = require_roles("therapist", "clinician")
_read = require_roles("therapist", "clinician", read=True)


@router.post("/{session_id}/virtual-device", status_code=202, response_model=WalkOut,
             summary="Walk a condition on the virtual Lokomat (live signals, then its recording)")
def walk(session_id: int, body: WalkIn, request: Request,
         db: Session = Depends(get_db, scope="function"),
         who: Principal = Depends(_walk)) -> dict[str, Any]:
    return walker_service.start_walk(db, who, request.app.state.session_walkers, session_id,
                                     body.condition_id, body.speedup)


@router.delete("/{session_id}/virtual-device", status_code=204, response_class=Response,
               summary="Stop the virtual walk",
               responses={204: {"description": "the walk stopped (or none was walking)"}})
def stop(session_id: int, request: Request, db: Session = Depends(get_db, scope="function"),
         who: Principal = Depends(_walk)) -> None:
    walker_service.stop_walk(db, who, request.app.state.session_walkers, session_id)


@router.get("/{session_id}/events", response_class=EventSourceResponse,
            responses=stream_responses("measurement and recording_stored"),
            summary="Live session events (SSE): measurement, recording_stored")
def session_events(session_id: int, request: Request,
                   ticket: StreamTicket = Depends(admit_stream, scope="function"),
                   db: Session = Depends(get_db, scope="function"),
                   _: Principal = Depends(_read)) -> EventSourceResponse:
    walker_service.require_session(db, session_id)
    walkers = request.app.state.session_walkers
    return event_stream_response(request, walker_service.session_stream(session_id),
                                 lambda _s: walker_service.walk_state(walkers, session_id),
                                 request_session=db, ticket=ticket)
