"""Live trials: start, state, live events, ✓/✗/? responses, apply, ratings, physiological, finish."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Request, Response
from sqlalchemy.orm import Session
from sse_starlette import EventSourceResponse

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.runtime import events
from gaitloop.trials import actions as svc
from gaitloop.trials.schemas import (
    ApplyIn,
    PhysiologicalOut,
    RecommendRequestedOut,
    ResponseIn,
    ResponseOut,
    StepRatingsIn,
    StepRatingsOut,
    TrialIn,
    TrialListItemOut,
    TrialStateOut,
)
from gaitloop.trials.view import trial_list, trial_state
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute
from gaitloop.web.sse import StreamTicket, admit_stream, event_stream_response, stream_responses

router = APIRouter(route_class=TransactionRoute, prefix="/trials", tags=["trials"])
_run = require_roles("clinician")
_rate = require_roles("clinician", "therapist")
_read = require_roles("clinician", "therapist", read=True)


@router.post("", status_code=201, response_model=TrialStateOut,
             summary="Start a trial with the active (or a chosen) model")
def start(body: TrialIn, request: Request, db: Session = Depends(get_db, scope="function"),
          who: Principal = Depends(_run)) -> dict[str, Any]:
    req = svc.StartRequest(body.subject_id, body.device, body.initial_settings, body.scenario,
                           body.speedup, body.strategy, body.model_id)
    trial = svc.begin_trial(db, who, req, request.app.state.trial_engine)
    return trial_state(db, trial.id)


@router.get("", response_model=list[TrialListItemOut], summary="Trials, newest first")
def list_trials(db: Session = Depends(get_db, scope="function"), _: Principal = Depends(_read),
                subject_id: int | None = None, limit: int = 100) -> list[dict[str, Any]]:
    return trial_list(db, subject_id, limit)


@router.get("/{trial_id}", response_model=TrialStateOut, summary="A trial's state with all steps")
def get_trial(trial_id: int, db: Session = Depends(get_db, scope="function"),
              _: Principal = Depends(_read)) -> dict[str, Any]:
    return trial_state(db, trial_id)


@router.get("/{trial_id}/events", response_class=EventSourceResponse,
            responses=stream_responses("the trial event kinds of GET /meta (event_kinds)"),
            summary="Live events (Server-Sent Events; replay with Last-Event-ID)")
def trial_events(trial_id: int, request: Request,
                 ticket: StreamTicket = Depends(admit_stream, scope="function"),
                 db: Session = Depends(get_db, scope="function"),
                 _: Principal = Depends(_read)) -> EventSourceResponse:
    svc.get_trial(db, trial_id)
    return event_stream_response(request, events.trial_stream(trial_id),
                                 lambda s: trial_state(s, trial_id), request_session=db,
                                 ticket=ticket)


@router.post("/{trial_id}/steps/{index}/response", response_model=ResponseOut,
             summary="✓ agree / ✗ disagree / ? unsure (idempotent by client_id)",
             responses={201: {"model": ResponseOut, "description": "the answer was logged"},
                        200: {"description": "this client_id was logged already (duplicate)"}})
def respond(trial_id: int, index: int, body: ResponseIn, response: Response,
            db: Session = Depends(get_db, scope="function"),
            who: Principal = Depends(_run)) -> ResponseOut:
    step, created = svc.respond(db, who, trial_id, index, body.answer, body.client_id,
                                body.reason)
    response.status_code = 201 if created else 200
    return ResponseOut(step=step.index, response=step.response, reason=step.response_reason,
                       client_id=step.response_client_id, duplicate=not created)


@router.post("/{trial_id}/steps/{index}/apply", response_model=TrialStateOut,
             summary="Apply the recommended change (or the clinician's own)")
def apply(trial_id: int, index: int, body: ApplyIn | None = None,
          db: Session = Depends(get_db, scope="function"),
          who: Principal = Depends(_run)) -> dict[str, Any]:
    svc.apply_change(db, who, trial_id, index, body.settings if body else None)
    return trial_state(db, trial_id)


@router.post("/{trial_id}/steps/{index}/ratings", response_model=StepRatingsOut,
             summary="Rate the four phases of the gait at this step (1–3 each)")
def rate(trial_id: int, index: int, body: StepRatingsIn, request: Request,
         db: Session = Depends(get_db, scope="function"),
         who: Principal = Depends(_rate)) -> StepRatingsOut:
    """A strategy that reads the walk's ratings is asked once they are saved (the walk must
    also be measured; whichever comes second triggers the recommendation)."""
    step = svc.rate_step(db, who, trial_id, index, body.model_dump(),
                         request.app.state.trial_engine)
    return StepRatingsOut(step=step.index, ratings_sum=step.ratings_sum)


@router.post("/{trial_id}/steps/{index}/recommend", status_code=202,
             response_model=RecommendRequestedOut,
             summary="Recommend for a measured step without waiting for its ratings")
def recommend_unrated(trial_id: int, index: int, request: Request,
                      db: Session = Depends(get_db, scope="function"),
                      who: Principal = Depends(_run)) -> RecommendRequestedOut:
    """The recommendation arrives as the ``recommendation`` (or ``stop``) event, marked
    ``with_ratings: false``; ratings saved meanwhile win (the first recommendation stands)."""
    svc.request_unrated_recommendation(db, who, trial_id, index, request.app.state.trial_engine)
    return RecommendRequestedOut(step=index, requested=True)


@router.post("/{trial_id}/physiological", response_model=PhysiologicalOut,
             summary="The therapist judges the gait physiological")
def physiological(trial_id: int, db: Session = Depends(get_db, scope="function"),
                  who: Principal = Depends(_rate)) -> PhysiologicalOut:
    step = svc.mark_physiological(db, who, trial_id)
    return PhysiologicalOut(step=step.index, therapist_physiological=True)


@router.post("/{trial_id}/finish", response_model=TrialStateOut,
             summary="End the trial (stops the virtual device)")
def finish(trial_id: int, request: Request, db: Session = Depends(get_db, scope="function"),
           who: Principal = Depends(_run)) -> dict[str, Any]:
    svc.finish_trial(db, who, trial_id, engine=request.app.state.trial_engine)
    return trial_state(db, trial_id)
