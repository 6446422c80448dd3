"""Model versions (train → job, list, inspect, activate) and jobs (state and live progress)."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.db.models import Job, ModelVersion
from gaitloop.learning import model_versions as model_service
from gaitloop.learning.schemas import JobOut, ModelOut, TrainIn
from gaitloop.runtime import audit, events, jobs
from gaitloop.web.deps import get_db
from gaitloop.web.errors import APIError
from gaitloop.web.routing import TransactionRoute
from gaitloop.web.sse import StreamTicket, admit_stream, event_stream_response

router = APIRouter(route_class=TransactionRoute, tags=["models"])
_research = require_roles("researcher")
_read_models = require_roles("researcher", "clinician", read=True)


@router.post("/models", status_code=202, response_model=JobOut,
             summary="Train a model version (returns the job)")
def train(body: TrainIn, request: Request, db: Session = Depends(get_db, scope="function"),
          who: Principal = Depends(_research)) -> JobOut:
    params = body.model_dump()
    job = jobs.create_job(db, request.app.state.job_runner, "train_model", params, who.user_id)
    audit.record(db, who, "model.train_requested", "job", job.id, None, params)
    return JobOut(**jobs.job_state(job))


@router.get("/models", response_model=list[ModelOut], summary="Model versions, newest first")
def list_models(db: Session = Depends(get_db, scope="function"), _: Principal = Depends(_read_models)) -> list:
    return [ModelOut(**model_service.model_summary(m)) for m in model_service.list_models(db)]


@router.get("/models/{model_id}", response_model=ModelOut, summary="One version with parameters")
def get_model(model_id: int, db: Session = Depends(get_db, scope="function"),
              _: Principal = Depends(_read_models)) -> ModelOut:
    m = db.get(ModelVersion, model_id)
    if m is None:
        raise APIError(404, "not_found", f"model {model_id} not found")
    return ModelOut(**model_service.model_summary(m, detail=True))


@router.post("/models/{model_id}/activate", response_model=ModelOut,
             summary="Make this version the one new trials use")
def activate(model_id: int, db: Session = Depends(get_db, scope="function"),
             who: Principal = Depends(_research)) -> ModelOut:
    try:
        m = model_service.activate(db, who, model_id)
    except model_service.ModelError as exc:
        raise APIError(exc.status, exc.code, exc.message) from None
    return ModelOut(**model_service.model_summary(m))


def _job(db: Session, job_id: int) -> Job:
    job = db.get(Job, job_id)
    if job is None:
        raise APIError(404, "not_found", f"job {job_id} not found")
    return job


@router.get("/jobs/{job_id}", response_model=JobOut, tags=["jobs"], summary="Job state")
def get_job(job_id: int, db: Session = Depends(get_db, scope="function"),
            _: Principal = Depends(_read_models)) -> JobOut:
    return JobOut(**jobs.job_state(_job(db, job_id)))


@router.get("/jobs/{job_id}/events", tags=["jobs"],
            summary="Live job progress (Server-Sent Events: job_progress, model_ready)")
def job_events(job_id: int, request: Request,
               ticket: StreamTicket = Depends(admit_stream, scope="function"),
               db: Session = Depends(get_db, scope="function"),
               _: Principal = Depends(_read_models)):  # type: ignore[no-untyped-def]
    _job(db, job_id)
    return event_stream_response(
        request, events.job_stream(job_id), lambda s: jobs.job_state(_job(s, job_id)),
        request_session=db, ticket=ticket)
