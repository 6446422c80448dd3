"""Live trials: start, state, live events, ✓/✗/? responses, apply, ratings, physiological, finish."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Request, Response
from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.core.protocol import SCENARIOS
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.db.hooks import on_commit
from gaitloop.db.models import StudySession, Subject, Trial
from gaitloop.runtime import events
from gaitloop.runtime.virtual_device import virtual_body
from gaitloop.sim.protocols import scenario_settings
from gaitloop.trials import actions as svc
from gaitloop.trials.schemas import ApplyIn, ResponseIn, StepRatingsIn, TrialIn
from gaitloop.trials.view import trial_state
from gaitloop.web.deps import get_db
from gaitloop.web.errors import APIError
from gaitloop.web.routing import TransactionRoute
from gaitloop.web.sse import StreamTicket, admit_stream, event_stream_response

router = APIRouter(route_class=TransactionRoute, prefix="/trials", tags=["trials"])
_run = require_roles("clinician")
_rate = require_roles("clinician", "therapist")
_read = require_roles("clinician", "therapist", read=True)


def _err(exc: svc.TrialError) -> APIError:
    return APIError(exc.status, exc.code, exc.message, exc.field)


def _scenario_settings(subject: Subject, scenario: int) -> dict[str, float]:
    """A Table VI scenario's initial settings on the virtual device: the scenario deviates from
    the virtual subject's hidden IPG, which only the simulator knows (hence ``gaitloop.sim``)."""

    body = virtual_body(subject.code, subject.height_cm, subject.weight_kg, subject.age_years,
                        subject.sex)
    values = scenario_settings(body, SCENARIOS[scenario - 1])
    return {k: float(v) for k, v in zip(SETTING_KEYS, values, strict=True)}


@router.post("", status_code=201, summary="Start a trial with the active (or a chosen) model")
def start(body: TrialIn, request: Request, db: Session = Depends(get_db, scope="function"),
          who: Principal = Depends(_run)) -> dict[str, Any]:
    subject = db.get(Subject, body.subject_id)
    if subject is None:
        raise APIError(404, "not_found", f"subject {body.subject_id} not found", "subject_id")
    if body.initial_settings is not None:
        initial = body.initial_settings
    elif body.scenario is not None and body.device == "virtual":
        initial = _scenario_settings(subject, body.scenario)
    else:
        raise APIError(422, "invalid",
                       "give initial_settings (or a scenario on the virtual device)",
                       "initial_settings")
    req = svc.StartRequest(body.subject_id, body.device, body.initial_settings, body.scenario,
                           body.speedup, body.strategy, body.model_id)
    try:
        trial = svc.start_trial(db, who, req, initial)
    except svc.TrialError as exc:
        raise _err(exc) from None
    engine = request.app.state.trial_engine
    trial_id = trial.id
    if trial.device == "virtual":
        on_commit(db, lambda: engine.start_virtual(trial_id))
    return trial_state(db, trial.id)


@router.get("", summary="Trials, newest first")
def list_trials(db: Session = Depends(get_db, scope="function"), _: Principal = Depends(_read),
                subject_id: int | None = None, limit: int = 100) -> list[dict[str, Any]]:
    q = select(Trial, Subject.code).join(StudySession, StudySession.id == Trial.session_id).join(
        Subject, Subject.id == StudySession.subject_id).order_by(Trial.id.desc()).limit(
        min(max(limit, 1), 1000))
    if subject_id is not None:
        q = q.where(Subject.id == subject_id)
    return [{"id": t.id, "subject": code, "state": t.state, "device": t.device,
             "scenario": t.scenario, "strategy": t.strategy, "model_id": t.model_id,
             "started_at": t.started_at.isoformat() if t.started_at else None,
             "outcome": t.outcome} for t, code in db.execute(q)]


@router.get("/{trial_id}", summary="A trial's state with all steps")
def get_trial(trial_id: int, db: Session = Depends(get_db, scope="function"),
              _: Principal = Depends(_read)) -> dict[str, Any]:
    try:
        return trial_state(db, trial_id)
    except svc.TrialError as exc:
        raise _err(exc) from None


@router.get("/{trial_id}/events",
            summary="Live events (Server-Sent Events; replay with Last-Event-ID)")
def trial_events(trial_id: int, request: Request,
                 ticket: StreamTicket = Depends(admit_stream, scope="function"),
                 db: Session = Depends(get_db, scope="function"),
                 _: Principal = Depends(_read)):  # type: ignore[no-untyped-def]
    if db.get(Trial, trial_id) is None:
        raise APIError(404, "not_found", f"trial {trial_id} not found")
    return event_stream_response(request, events.trial_stream(trial_id),
                                 lambda s: trial_state(s, trial_id), request_session=db,
                                 ticket=ticket)


@router.post("/{trial_id}/steps/{index}/response",
             summary="✓ agree / ✗ disagree / ? unsure (idempotent by client_id)")
def respond(trial_id: int, index: int, body: ResponseIn, response: Response,
            db: Session = Depends(get_db, scope="function"), who: Principal = Depends(_run)) -> dict[str, Any]:
    try:
        step, created = svc.respond(db, who, trial_id, index, body.answer, body.client_id,
                                    body.reason)
    except svc.TrialError as exc:
        raise _err(exc) from None
    response.status_code = 201 if created else 200
    return {"step": step.index, "response": step.response, "reason": step.response_reason,
            "client_id": step.response_client_id, "duplicate": not created}


@router.post("/{trial_id}/steps/{index}/apply",
             summary="Apply the recommended change (or the clinician's own)")
def apply(trial_id: int, index: int, body: ApplyIn | None = None,
          db: Session = Depends(get_db, scope="function"), who: Principal = Depends(_run)) -> dict[str, Any]:
    try:
        svc.apply_change(db, who, trial_id, index, body.settings if body else None)
    except svc.TrialError as exc:
        raise _err(exc) from None
    return trial_state(db, trial_id)


@router.post("/{trial_id}/steps/{index}/ratings",
             summary="Rate the four phases of the gait at this step (1–3 each)")
def rate(trial_id: int, index: int, body: StepRatingsIn, request: Request,
         db: Session = Depends(get_db, scope="function"),
         who: Principal = Depends(_rate)) -> dict[str, Any]:
    """A strategy that reads the walk's ratings is asked once they are saved (the walk must
    also be measured; whichever comes second triggers the recommendation)."""
    try:
        step = svc.rate_step(db, who, trial_id, index, body.model_dump())
    except svc.TrialError as exc:
        raise _err(exc) from None
    engine = request.app.state.trial_engine
    on_commit(db, lambda: engine.ratings_saved(trial_id, index))
    return {"step": step.index, "ratings_sum": step.ratings_sum}


@router.post("/{trial_id}/steps/{index}/recommend", status_code=202,
             summary="Recommend for a measured step without waiting for its ratings")
def recommend_unrated(trial_id: int, index: int, request: Request,
                      db: Session = Depends(get_db, scope="function"),
                      who: Principal = Depends(_run)) -> dict[str, Any]:
    """The recommendation arrives as the ``recommendation`` (or ``stop``) event, marked
    ``with_ratings: false``; ratings saved meanwhile win (the first recommendation stands)."""
    try:
        svc.request_unrated_recommendation(db, who, trial_id, index)
    except svc.TrialError as exc:
        raise _err(exc) from None
    engine = request.app.state.trial_engine
    on_commit(db, lambda: engine.recommend_unrated(trial_id, index))
    return {"step": index, "requested": True}


@router.post("/{trial_id}/physiological", summary="The therapist judges the gait physiological")
def physiological(trial_id: int, db: Session = Depends(get_db, scope="function"),
                  who: Principal = Depends(_rate)) -> dict[str, Any]:
    try:
        step = svc.mark_physiological(db, who, trial_id)
    except svc.TrialError as exc:
        raise _err(exc) from None
    return {"step": step.index, "therapist_physiological": True}


@router.post("/{trial_id}/finish", summary="End the trial (stops the virtual device)")
def finish(trial_id: int, request: Request, db: Session = Depends(get_db, scope="function"),
           who: Principal = Depends(_run)) -> dict[str, Any]:
    try:
        svc.finish_trial(db, who, trial_id)
    except svc.TrialError as exc:
        raise _err(exc) from None
    engine = request.app.state.trial_engine
    on_commit(db, lambda: engine.stop(trial_id))
    return trial_state(db, trial_id)
