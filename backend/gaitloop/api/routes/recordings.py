"""A condition's recording: upload (CSV or JSON as the request body), metadata, CSV download."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import PlainTextResponse
from sqlalchemy.orm import Session

from gaitloop.api.auth import Principal, require_roles
from gaitloop.api.deps import get_db
from gaitloop.api.errors import APIError
from gaitloop.api.lookup import service_error
from gaitloop.api.routes.sessions import get_condition_or_404
from gaitloop.api.routing import TransactionRoute
from gaitloop.api.schemas.recordings import RecordingOut
from gaitloop.services import recordings as recording_service

router = APIRouter(route_class=TransactionRoute, tags=["recordings"])
uploader = require_roles("therapist", "clinician", "device")
reader = require_roles("therapist", "clinician", read=True)
DEFAULT_MAX_UPLOAD_BYTES = 64 * 1024 * 1024
_FORMATS = {"text/csv": "csv", "application/csv": "csv", "text/plain": "csv",
            "application/json": "json"}


def _limit(request: Request) -> int:
    return int(getattr(request.app.state, "max_upload_bytes", DEFAULT_MAX_UPLOAD_BYTES))


def _too_large(limit: int) -> APIError:
    return APIError(413, "too_large",
                    f"the upload exceeds the limit of {limit} bytes ({limit / 2**20:.1f} MiB); "
                    "split the recording or lower the sample rate", "body")


async def upload_body(request: Request) -> bytes:
    """The request body, refused with 413 as soon as it exceeds the upload limit."""
    limit = _limit(request)
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > limit:
        raise _too_large(limit)
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise _too_large(limit)
        chunks.append(chunk)
    return b"".join(chunks)


def _format(request: Request, explicit: str | None) -> str:
    if explicit:
        return explicit
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype in _FORMATS:
        return _FORMATS[ctype]
    raise APIError(415, "unsupported_media_type",
                   "send the file as the body with Content-Type text/csv or application/json "
                   "(or give ?format=csv|json)", "content-type")


@router.post("/conditions/{condition_id}/recording", response_model=RecordingOut,
             status_code=201, summary="Upload the condition's recording (CSV or JSON)")
def upload(
    condition_id: int,
    request: Request,
    sample_rate: float | None = Query(None, gt=0, description="Hz; CSV without a time column"),
    format: Literal["csv", "json"] | None = Query(None, description="override Content-Type"),
    principal: Principal = Depends(uploader),
    raw: bytes = Depends(upload_body),
    db: Session = Depends(get_db, scope="function"),
) -> RecordingOut:
    """Validated (the rules of docs/data-formats.md), features computed (Table II), stored
    compressed with a checksum. A bad file gets 422 naming the row/column and the rule; nothing is
    stored."""
    condition = get_condition_or_404(db, condition_id)
    fmt = _format(request, format)
    try:
        row = recording_service.store_upload(db, principal, condition, raw, fmt, sample_rate)
    except recording_service.UploadError as exc:
        err = service_error(exc)
        if err.status == 422:
            err.code = "invalid_recording"
        raise err from None
    return RecordingOut(**recording_service.metadata(row))


@router.get("/conditions/{condition_id}/recording", response_model=RecordingOut,
            summary="Recording metadata and features (?download=csv for the signals)",
            responses={200: {"content": {"text/csv": {}}}})
def get_recording(
    condition_id: int,
    download: Literal["csv"] | None = None,
    _: Principal = Depends(reader),
    db: Session = Depends(get_db, scope="function"),
) -> RecordingOut | PlainTextResponse:
    condition = get_condition_or_404(db, condition_id)
    row = recording_service.recording_of(db, condition.id)
    if row is None:
        raise APIError(404, "not_found", f"condition {condition_id} has no recording",
                       "condition_id")
    if download == "csv":
        return PlainTextResponse(
            recording_service.recording_csv(row), media_type="text/csv",
            headers={"Content-Disposition":
                     f'attachment; filename="condition-{condition_id}.csv"'},
        )
    return RecordingOut(**recording_service.metadata(row))
