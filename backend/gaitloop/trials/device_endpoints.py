"""Device ingest: the path a robot adapter pushes samples and applied settings through.

A robot adapter authenticates with a service token (``Authorization: Bearer``, scope ingest),
watches ``GET /devices/{trial_id}/events`` for ``settings_applied``, applies them on the robot, confirms
with ``POST /devices/{trial_id}/settings``, and streams samples in chunks to
``POST /devices/{trial_id}/samples``. The virtual Lokomat uses the same engine entry points
in-process.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Request
from sqlalchemy.orm import Session
from sse_starlette import EventSourceResponse

from gaitloop.accounts.dependencies import Principal, require_device
from gaitloop.runtime import events
from gaitloop.trials import device_ingest as service
from gaitloop.trials.schemas import DeviceSettingsIn, DeviceSettingsOut, SamplesIn, SamplesOut
from gaitloop.web.deps import get_db, reads_only
from gaitloop.web.routing import TransactionRoute
from gaitloop.web.sse import StreamTicket, admit_stream, event_stream_response, stream_responses

router = APIRouter(route_class=TransactionRoute, prefix="/devices", tags=["devices"])
_device = require_device("admin")


@router.get("/{trial_id}/events", response_class=EventSourceResponse,
            responses=stream_responses("state (trial, state, step, settings), then "
                                       + ", ".join(sorted(service.DEVICE_EVENT_KINDS))),
            summary="What the robot is told (Server-Sent Events; replay with Last-Event-ID)")
def device_events(trial_id: int, request: Request,
                  ticket: StreamTicket = Depends(admit_stream, scope="function"),
                  db: Session = Depends(get_db, scope="function"),
                  _: Principal = Depends(_device)) -> EventSourceResponse:
    service.watched_trial(db, trial_id)
    return event_stream_response(request, events.trial_stream(trial_id),
                                 lambda s: service.device_state(s, trial_id), request_session=db,
                                 ticket=ticket, kinds=service.DEVICE_EVENT_KINDS)


@router.post("/{trial_id}/samples", response_model=SamplesOut,
             response_model_exclude_unset=True, summary="A chunk of samples from the robot")
@reads_only
def samples(trial_id: int, body: SamplesIn, request: Request,
            db: Session = Depends(get_db, scope="function"),
            _: Principal = Depends(_device)) -> dict[str, Any]:
    return service.ingest_samples(db, request.app.state.trial_engine, trial_id, body.channels,
                                  body.sample_rate)


@router.post("/{trial_id}/settings", response_model=DeviceSettingsOut,
             summary="Settings now in effect on the robot")
def settings_applied(trial_id: int, body: DeviceSettingsIn, request: Request,
                     db: Session = Depends(get_db, scope="function"),
                     who: Principal = Depends(_device)) -> dict[str, Any]:
    return service.confirm_settings(db, who, request.app.state.trial_engine, trial_id,
                                    body.settings)
