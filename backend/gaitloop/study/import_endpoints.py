"""Study imports as jobs: upload a zip (manifest.csv + recordings), follow its progress, read what
was imported or every problem found.

Included by the study router (paths under ``/study``). Researchers and admins.
"""

from __future__ import annotations

import re
from typing import Any

from fastapi import APIRouter, Depends, Query, Request
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.errors import DomainError
from gaitloop.study import import_job as service
from gaitloop.study.import_schemas import StudyImportOut
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, tags=["study"])
_research = require_roles("researcher")
_read = require_roles("researcher", read=True)

#: the largest zip a study import takes (512 MiB: 16 subjects × 32 conditions of 75 s are ~150 MiB)
MAX_IMPORT_BYTES = 512 * 1024 * 1024


def _raters(text: str | None) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in filter(None, (p.strip() for p in (text or "").split(","))):
        name, sep, username = item.partition("=")
        if not sep or not name.strip() or not username.strip():
            raise DomainError("invalid", f"raters: {item!r}; write NAME=USERNAME, comma "
                                         "separated", "raters")
        out[name.strip()] = username.strip()
    return out


async def _zip_body(request: Request) -> bytes:
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > MAX_IMPORT_BYTES:
        raise DomainError("too_large", f"the upload exceeds {MAX_IMPORT_BYTES // 2**20} MiB",
                          "body", status=413)
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_IMPORT_BYTES:
            raise DomainError("too_large", f"the upload exceeds {MAX_IMPORT_BYTES // 2**20} "
                                           "MiB", "body", status=413)
        chunks.append(chunk)
    return b"".join(chunks)


@router.post("/imports", status_code=202, response_model=StudyImportOut,
             summary="Import a study from a zip (manifest.csv and the recordings) as a job")
def request_import(
    request: Request,
    filename: str | None = Query(None, max_length=255, description="the zip's name (for "
                                                                    "messages)"),
    raters: str | None = Query(None, description="NAME=USERNAME,… manifest raters who are "
                                                 "accounts; others become rater codes"),
    who: Principal = Depends(_research),
    body: bytes = Depends(_zip_body),
    db: Session = Depends(get_db, scope="function"),
) -> StudyImportOut:
    """The zip is stored and imported by a job; follow it with ``GET /study/imports/{id}``. The
    import is all or nothing: a refused one lists every problem (row and column) and stores no
    study data; the same manifest and files again change nothing (status ``unchanged``)."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype not in ("application/zip", "application/x-zip-compressed",
                     "application/octet-stream"):
        raise DomainError("unsupported_media_type", "send the zip as the body with "
                                                    "Content-Type application/zip", "content-type",
                          status=415)
    mapping = _raters(raters)
    name = (filename or "").strip() or _disposition_name(request) or "the uploaded zip"
    row, job = service.create_import(db, request.app.state.job_runner, who, name, body, mapping)
    return StudyImportOut(**service.import_state(row, job))


def _disposition_name(request: Request) -> str | None:
    match = re.search(r'filename="?([^";]+)"?', request.headers.get("content-disposition", ""))
    return match.group(1).strip() if match else None


@router.get("/imports", response_model=list[StudyImportOut],
            summary="Study imports, newest first (with their jobs)")
def list_imports(limit: int = Query(100, ge=1, le=1000), offset: int = Query(0, ge=0),
                 db: Session = Depends(get_db, scope="function"),
                 _: Principal = Depends(_read)) -> list[StudyImportOut]:
    return [StudyImportOut(**s) for s in service.list_imports(db, limit, offset)]


@router.get("/imports/{import_id}", response_model=StudyImportOut,
            summary="One study import: status, progress, summary or problems")
def get_import(import_id: int, db: Session = Depends(get_db, scope="function"),
               _: Principal = Depends(_read)) -> dict[str, Any]:
    return service.get_import(db, import_id)
