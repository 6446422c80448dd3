"""Study exports as jobs: request one (→ job with progress), list them, download the stored file.

Included by the study router (paths under ``/study``). Roles as for ``GET /study/export``:
researchers and admins.
"""

from __future__ import annotations

import base64
from typing import Any, Literal

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import StreamingResponse
from pydantic import BaseModel, ConfigDict, Field
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.db.models import Job, StudyExport
from gaitloop.exports import export_job as service
from gaitloop.exports import study_tables as study_service
from gaitloop.exports.export_store import iter_chunks
from gaitloop.learning.schemas import JobOut
from gaitloop.runtime import audit, jobs
from gaitloop.web.deps import get_db, write_session
from gaitloop.web.errors import APIError
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, tags=["study"])
_research = require_roles("researcher", "admin")
_read = require_roles("researcher", "admin", read=True)

#: the response header carrying the file's SHA-256 (hex); ``Repr-Digest`` has it too (RFC 9530)
CHECKSUM_HEADER = "X-Content-SHA256"


class ExportIn(BaseModel):
    """What to export: the format, whether signal files go in, and the study filter of
    ``GET /study/export``."""

    model_config = ConfigDict(extra="forbid")

    format: Literal["zip", "json"] = "zip"
    signals: bool = Field(True, description="include per-condition signal files (zip only)")
    date_from: str | None = Field(None, description="sessions started on/after (ISO date)")
    date_to: str | None = Field(None, description="sessions started on/before (ISO date)")
    kind: str | None = Field(None, description="data_collection | closed_loop")
    subject: list[str] | None = Field(None, description="subject codes")


class ExportJobOut(JobOut):
    export_id: int


@router.post("/exports", status_code=202, response_model=ExportJobOut,
             summary="Export the study as a job (zip with signal files, or JSON) for download")
def request_export(body: ExportIn, request: Request,
                   db: Session = Depends(get_db, scope="function"),
                   who: Principal = Depends(_research)) -> ExportJobOut:
    if body.format == "json" and body.signals:
        raise APIError(422, "invalid", "signal files exist only in the zip: signals must be "
                                       "false for format json", "signals")
    try:
        flt = study_service.parse_filter(body.date_from, body.date_to, body.kind, body.subject)
    except study_service.FilterError as exc:
        raise APIError(422, "invalid", exc.message, exc.field) from None
    job = service.create_export(db, request.app.state.job_runner, who.user_id, body.format,
                                body.signals, flt)
    audit.record(db, who, "study.export_requested", "study_export", job.params["export_id"],
                 None, {"job_id": job.id, **job.params})
    return ExportJobOut(**jobs.job_state(job), export_id=job.params["export_id"])


@router.get("/exports", summary="Requested exports, newest first (with their jobs)")
def list_exports(limit: int = Query(100, ge=1, le=1000), offset: int = Query(0, ge=0),
                 db: Session = Depends(get_db, scope="function"),
                 _: Principal = Depends(_read)) -> list[dict[str, Any]]:
    return service.list_exports(db, limit, offset)


@router.get("/exports/{export_id}", summary="One export: status, job progress, size, checksum")
def get_export(export_id: int, db: Session = Depends(get_db, scope="function"),
               _: Principal = Depends(_read)) -> dict[str, Any]:
    found = service.list_exports(db, export_id=export_id)
    if not found:
        raise APIError(404, "not_found", f"export {export_id} not found")
    return found[0]


@router.get("/exports/{export_id}/download", response_class=StreamingResponse,
            summary="The stored export file, streamed; audited")
def download(export_id: int, request: Request, db: Session = Depends(get_db, scope="function"),
             who: Principal = Depends(_read)) -> StreamingResponse:
    """The audit entry is committed (in a short write transaction) before the first byte."""
    row = db.get(StudyExport, export_id)
    if row is None:
        raise APIError(404, "not_found", f"export {export_id} not found")
    job = db.get(Job, row.job_id) if row.job_id is not None and row.sha256 is None else None
    status = service.export_status(row, job)
    if status == "expired":
        raise APIError(410, "expired", f"export {export_id} expired and is being removed; "
                                       "request a new one")
    if status != "ready":
        raise APIError(409, "not_ready", f"export {export_id} is {status}, not ready")
    with write_session(request) as w:
        audit.record(w, who, "study.export_download", "study_export", row.id, None,
                     {"filename": row.filename, "format": row.format, "signals": row.signals,
                      "sha256": row.sha256, "size_bytes": row.size_bytes, **row.filter})
    assert row.sha256 is not None
    digest = base64.b64encode(bytes.fromhex(row.sha256)).decode()
    headers = {"Content-Disposition": f'attachment; filename="{row.filename}"',
               "Content-Length": str(row.size_bytes), CHECKSUM_HEADER: row.sha256,
               "Repr-Digest": f"sha-256=:{digest}:", "Cache-Control": "no-store"}
    media = "application/zip" if row.format == "zip" else "application/json"
    return StreamingResponse(iter_chunks(request.app.state.session_factory, row.id, row.n_chunks),
                             media_type=media, headers=headers)

