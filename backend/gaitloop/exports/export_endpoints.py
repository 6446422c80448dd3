"""Study exports as jobs: request one (→ job with progress), list them, download the stored file.

Included by the study router (paths under ``/study``). Roles as for ``GET /study/export``:
researchers and admins.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import StreamingResponse
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.exports import downloads
from gaitloop.exports import export_job as service
from gaitloop.exports.schemas import ExportIn, ExportJobOut, ExportOut
from gaitloop.runtime import jobs
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, tags=["study"])
_research = require_roles("researcher")
_read = require_roles("researcher", read=True)

CHECKSUM_HEADER = downloads.CHECKSUM_HEADER


@router.post("/exports", status_code=202, response_model=ExportJobOut,
             summary="Export the study as a job (zip with signal files, or JSON) for download")
def request_export(body: ExportIn, request: Request,
                   db: Session = Depends(get_db, scope="function"),
                   who: Principal = Depends(_research)) -> ExportJobOut:
    job = downloads.request_export(db, request.app.state.job_runner, who, body.format,
                                   body.signals, body.date_from, body.date_to, body.kind,
                                   body.subject)
    return ExportJobOut(**jobs.job_state(job), export_id=job.params["export_id"])


@router.get("/exports", response_model=list[ExportOut],
            summary="Requested exports, newest first (with their jobs)")
def list_exports(limit: int = Query(100, ge=1, le=1000), offset: int = Query(0, ge=0),
                 db: Session = Depends(get_db, scope="function"),
                 _: Principal = Depends(_read)) -> list[dict[str, Any]]:
    return service.list_exports(db, limit, offset)


@router.get("/exports/{export_id}", response_model=ExportOut,
            summary="One export: status, job progress, size, checksum")
def get_export(export_id: int, db: Session = Depends(get_db, scope="function"),
               _: Principal = Depends(_read)) -> dict[str, Any]:
    return downloads.get_export(db, export_id)


@router.get("/exports/{export_id}/download", response_class=StreamingResponse,
            summary="The stored export file, streamed; audited",
            responses={200: {"description": f"the file as an attachment; {CHECKSUM_HEADER} and "
                                            "Repr-Digest carry its SHA-256",
                             "content": {"application/zip": {}, "application/json": {}}},
                       409: {"description": "the export is not ready yet"},
                       410: {"description": "the export expired"}})
def download(export_id: int, request: Request, db: Session = Depends(get_db, scope="function"),
             who: Principal = Depends(_read)) -> StreamingResponse:
    """The audit entry is committed (in a short write transaction) before the first byte."""
    out = downloads.open_download(db, request.app.state.session_factory, who, export_id)
    return StreamingResponse(out.chunks, media_type=out.media_type, headers=out.headers)
