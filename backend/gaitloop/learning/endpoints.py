"""Model versions (train → job, list, inspect, activate) and jobs (state and live progress)."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from sqlalchemy.orm import Session
from sse_starlette import EventSourceResponse

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.learning import model_versions as model_service
from gaitloop.learning import training as training_service
from gaitloop.learning.schemas import JobOut, ModelOut, TrainIn
from gaitloop.runtime import events, jobs
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute
from gaitloop.web.sse import StreamTicket, admit_stream, event_stream_response, stream_responses

router = APIRouter(route_class=TransactionRoute, tags=["models"])
_research = require_roles("researcher")
_read_models = require_roles("researcher", "clinician", read=True)


@router.post("/models", status_code=202, response_model=JobOut,
             summary="Train a model version (returns the job)")
def train(body: TrainIn, request: Request, db: Session = Depends(get_db, scope="function"),
          who: Principal = Depends(_research)) -> JobOut:
    job = training_service.request_training(db, request.app.state.job_runner, who,
                                            body.model_dump())
    return JobOut(**jobs.job_state(job))


@router.get("/models", response_model=list[ModelOut], summary="Model versions, newest first")
def list_models(db: Session = Depends(get_db, scope="function"),
                _: Principal = Depends(_read_models)) -> list[ModelOut]:
    return [ModelOut(**model_service.model_summary(m)) for m in model_service.list_models(db)]


@router.get("/models/{model_id}", response_model=ModelOut, summary="One version with parameters")
def get_model(model_id: int, db: Session = Depends(get_db, scope="function"),
              _: Principal = Depends(_read_models)) -> ModelOut:
    m = model_service.get_model(db, model_id)
    return ModelOut(**model_service.model_summary(m, detail=True))


@router.post("/models/{model_id}/activate", response_model=ModelOut,
             summary="Make this version the one new trials use")
def activate(model_id: int, db: Session = Depends(get_db, scope="function"),
             who: Principal = Depends(_research)) -> ModelOut:
    return ModelOut(**model_service.model_summary(model_service.activate(db, who, model_id)))


@router.get("/jobs/{job_id}", response_model=JobOut, tags=["jobs"], summary="Job state")
def get_job(job_id: int, db: Session = Depends(get_db, scope="function"),
            _: Principal = Depends(_read_models)) -> JobOut:
    return JobOut(**jobs.job_state(training_service.get_job(db, job_id)))


@router.get("/jobs/{job_id}/events", tags=["jobs"], response_class=EventSourceResponse,
            responses=stream_responses("job_progress (and model_ready for a training job)"),
            summary="Live job progress (Server-Sent Events: job_progress, model_ready)")
def job_events(job_id: int, request: Request,
               ticket: StreamTicket = Depends(admit_stream, scope="function"),
               db: Session = Depends(get_db, scope="function"),
               _: Principal = Depends(_read_models)) -> EventSourceResponse:
    training_service.get_job(db, job_id)
    return event_stream_response(
        request, events.job_stream(job_id),
        lambda s: jobs.job_state(training_service.get_job(s, job_id)),
        request_session=db, ticket=ticket)
