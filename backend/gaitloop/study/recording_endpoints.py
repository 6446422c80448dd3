"""A condition's recording: upload (CSV or JSON as the request body), metadata, CSV download."""

from __future__ import annotations

import json
import re
from typing import Literal

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import PlainTextResponse
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.core.protocol import TRANSIENT_S
from gaitloop.errors import DomainError
from gaitloop.study import channel_map_endpoints as channel_map_routes
from gaitloop.study import recordings as recording_service
from gaitloop.study.recording_schemas import RecordingOut
from gaitloop.study.session_endpoints import get_condition_or_404
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, tags=["recordings"])
uploader = require_roles("therapist", "clinician", "device")
reader = require_roles("therapist", "clinician", read=True)
router.include_router(channel_map_routes.router)  # saved maps live with the uploads that use them
DEFAULT_MAX_UPLOAD_BYTES = 64 * 1024 * 1024
_FORMATS = {"text/csv": "csv", "application/csv": "csv", "text/plain": "csv",
            "application/json": "json"}


def _limit(request: Request) -> int:
    return int(getattr(request.app.state, "max_upload_bytes", DEFAULT_MAX_UPLOAD_BYTES))


def _too_large(limit: int) -> DomainError:
    return DomainError("too_large",
                       f"the upload exceeds the limit of {limit} bytes ({limit / 2**20:.1f} MiB); "
                       "split the recording or lower the sample rate", "body", status=413)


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
    raise DomainError("unsupported_media_type",
                      "send the file as the body with Content-Type text/csv or application/json "
                      "(or give ?format=csv|json)", "content-type", status=415)


def _channel_map(text: str | None) -> dict[str, str] | None:
    """The ``channel_map`` query parameter: a JSON object {file column: gaitloop channel}."""
    if text is None or not text.strip():
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DomainError("invalid", f"channel_map: not JSON ({exc.msg})", "channel_map") \
            from None
    if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
        raise DomainError("invalid", 'channel_map: a JSON object {"file column": "channel"}',
                          "channel_map")
    return value


def _file_name(request: Request, explicit: str | None, fmt: str) -> str:
    """The uploaded file's name: ``?filename=``, the Content-Disposition filename, or a stand-in."""
    if explicit and explicit.strip():
        return explicit.strip()
    disposition = request.headers.get("content-disposition", "")
    match = re.search(r'filename="?([^";]+)"?', disposition)
    return match.group(1).strip() if match else f"the uploaded {fmt.upper()} file"


@router.post("/conditions/{condition_id}/recording", response_model=RecordingOut,
             status_code=201, summary="Upload the condition's recording (CSV or JSON)")
def upload(
    condition_id: int,
    request: Request,
    sample_rate: float | None = Query(None, gt=0, description="Hz; CSV without a time column"),
    format: Literal["csv", "json"] | None = Query(None, description="override Content-Type"),
    transient_s: float = Query(TRANSIENT_S, description="s left out of the features at the start "
                               "(0 for a recording of the steady walk only)"),
    channel_map: str | None = Query(None, description='JSON {"file column": "channel"}'),
    channel_map_name: str | None = Query(None, max_length=64,
                                         description="a saved channel map (GET /channel-maps)"),
    filename: str | None = Query(None, max_length=255,
                                 description="the file's name, for error messages"),
    principal: Principal = Depends(uploader),
    raw: bytes = Depends(upload_body),
    db: Session = Depends(get_db, scope="function"),
) -> RecordingOut:
    """Validated (the rules of docs/data-formats.md), channels renamed (channel map, aliases),
    units converted to SI, features computed (Table II) after ``transient_s``, stored compressed
    with a checksum. A bad file gets 422 naming the file, row, column and rule; nothing is
    stored."""
    condition = get_condition_or_404(db, condition_id)
    fmt = _format(request, format)
    row = recording_service.store_upload(
        db, principal, condition, raw, fmt, sample_rate, transient_s=transient_s,
        channel_map_name=channel_map_name, channel_map=_channel_map(channel_map),
        device_id=principal.token_id if principal.is_device else None,
        filename=_file_name(request, filename, fmt))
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
    row = recording_service.require_recording(db, condition.id)
    if download == "csv":
        return PlainTextResponse(
            recording_service.recording_csv(row), media_type="text/csv",
            headers={"Content-Disposition":
                     f'attachment; filename="condition-{condition_id}.csv"'},
        )
    return RecordingOut(**recording_service.metadata(row))
