"""Study routes: Table VII and ✓/✗/? agreement from logged trials, inter-rater agreement,
Tables III–V as a job, replay of another model version, exports and the HTML report."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import HTMLResponse, Response
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.exports import downloads
from gaitloop.exports import study_tables as study_service
from gaitloop.exports.export_endpoints import router as exports_router
from gaitloop.exports.report import render_report
from gaitloop.exports.schemas import (
    AgreementOut,
    EvaluateIn,
    InterraterOut,
    ReplayIn,
    ReplayOut,
    Table7Out,
)
from gaitloop.learning.evaluation_job import request_evaluation
from gaitloop.learning.schemas import JobOut
from gaitloop.runtime import jobs
from gaitloop.study.import_endpoints import router as imports_router
from gaitloop.trials.replay import replay as replay_trials
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, prefix="/study", tags=["study"])
_research = require_roles("researcher")
_read = require_roles("researcher", read=True)


def study_filter(
    date_from: str | None = Query(None, description="sessions started on/after (ISO date)"),
    date_to: str | None = Query(None, description="sessions started on/before (ISO date)"),
    kind: str | None = Query(None, description="data_collection | closed_loop"),
    subject: list[str] | None = Query(None, description="subject code (repeatable)"),
) -> study_service.StudyFilter:
    return study_service.parse_filter(date_from, date_to, kind, subject)


@router.get("/table7", response_model=Table7Out,
            summary="Table VII per subject and overall, all trials and per strategy")
def table7(flt: study_service.StudyFilter = Depends(study_filter),
           include_running: bool = Query(False),
           db: Session = Depends(get_db, scope="function"),
           _: Principal = Depends(_read)) -> dict[str, Any]:
    return study_service.study_table7(db, flt, include_running)


@router.get("/agreement", response_model=AgreementOut,
            summary="✓/✗/? answers per therapist and per setting, per strategy")
def agreement(flt: study_service.StudyFilter = Depends(study_filter),
              include_running: bool = Query(False),
              db: Session = Depends(get_db, scope="function"),
              _: Principal = Depends(_read)) -> dict[str, Any]:
    return study_service.response_agreement(db, flt, include_running)


@router.get("/interrater", response_model=InterraterOut,
            summary="Inter-rater agreement per phase (exact, weighted κ, α)")
def interrater(flt: study_service.StudyFilter = Depends(study_filter),
               n_boot: int = Query(1000, ge=0, le=10000),
               seed: int = Query(0, ge=0),
               weights: str = Query("linear", pattern="^(linear|quadratic|none)$"),
               db: Session = Depends(get_db, scope="function"),
               _: Principal = Depends(_read)) -> dict[str, Any]:
    return study_service.interrater(db, flt, n_boot=n_boot, seed=seed, weights=weights)


@router.post("/evaluate", status_code=202, response_model=JobOut,
             summary="Tables III–V by cross-validation on a model's training data (→ job)")
def evaluate(body: EvaluateIn, request: Request, db: Session = Depends(get_db, scope="function"),
             who: Principal = Depends(_research)) -> JobOut:
    job = request_evaluation(db, request.app.state.job_runner, who, body.model_dump())
    return JobOut(**jobs.job_state(job))


@router.post("/replay", response_model=ReplayOut,
             summary="What another model version would have recommended at each logged step, "
                     "and how that agrees with the log and the answers")
def replay(body: ReplayIn, db: Session = Depends(get_db, scope="function"),
           _: Principal = Depends(_read)) -> dict[str, Any]:
    flt = study_service.parse_filter(body.date_from, body.date_to, body.kind, body.subject)
    return replay_trials(db, body.model_id, body.strategy, flt, body.trial_ids,
                         body.include_steps)


#: most samples (time points, all signal files together) ``GET /study/export?signals=true``
#: builds inside the request: ≈ 50 min of walking at 100 Hz, ~3 s and ~25 MB (docs/performance.md
#: "Exports"); more is 413 — ``POST /study/exports`` runs it as a job
GET_SIGNALS_LIMIT = 300_000


@router.get("/export", response_class=Response,
            summary="Export: Frictionless Data Package (zip) or JSON",
            responses={200: {"description": "the data package (zip) or the JSON document, as an "
                                            "attachment",
                             "content": {"application/zip": {}, "application/json": {}}},
                       413: {"description": "too many signal samples for one request: use "
                                            "POST /study/exports"}})
def export(request: Request, flt: study_service.StudyFilter = Depends(study_filter),
           format: str = Query("zip", pattern="^(zip|json)$"),
           signals: bool = Query(False, description="include per-condition signal files (zip; at "
                                 f"most {GET_SIGNALS_LIMIT} samples in all, else 413: use POST "
                                 "/study/exports)"),
           db: Session = Depends(get_db, scope="function"),
           who: Principal = Depends(_read)) -> Response:
    """Built in the request's read transaction; the audit entry is committed in a short write
    transaction of its own once the export is built, before it is sent (no export leaves
    without its entry, and a failed export records none)."""
    out = downloads.export_now(db, request.app.state.session_factory, who, flt, format, signals,
                               GET_SIGNALS_LIMIT)
    return Response(out.content, media_type=out.media_type, headers=out.headers)


@router.get("/report", response_class=HTMLResponse,
            summary="Printable HTML report: tables and one Fig. 6-style timeline per trial",
            responses={200: {"description": "the report page (an attachment with download=true)",
                             "content": {"text/html": {}}}})
def report(flt: study_service.StudyFilter = Depends(study_filter),
           n_boot: int = Query(200, ge=0, le=5000),
           download: bool = Query(False),
           db: Session = Depends(get_db, scope="function"),
           _: Principal = Depends(_read)) -> HTMLResponse:
    html = render_report(db, flt, n_boot=n_boot)
    headers = {"Content-Disposition": 'attachment; filename="gaitloop-report.html"'} \
        if download else {}
    return HTMLResponse(html, headers=headers)


# POST/GET /study/exports…: the export as a job (exports/export_endpoints.py)
router.include_router(exports_router)
router.include_router(imports_router)
