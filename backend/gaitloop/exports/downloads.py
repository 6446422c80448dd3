"""What the export routes hand out, as units of work: the study export built inside a request
(``GET /study/export``), an export job requested (``POST /study/exports``), and a stored export
streamed (``GET /study/exports/{id}/download``). Each leaves an audit entry.

A download is read in the request's read transaction; its audit entry is committed in a short
write transaction of its own (``factory``) once the file is ready, before the first byte is sent
— no export leaves without its entry, and a failed one records none.
"""

from __future__ import annotations

import base64
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from gaitloop.db.models import Job, StudyExport
from gaitloop.errors import DomainError
from gaitloop.exports import study_export as exports
from gaitloop.exports.export_job import create_export, export_status, list_exports
from gaitloop.exports.export_store import iter_chunks
from gaitloop.exports.study_tables import StudyFilter, parse_filter
from gaitloop.runtime import audit, jobs
from gaitloop.runtime.audit import Actor

__all__ = ["CHECKSUM_HEADER", "Download", "export_now", "get_export", "open_download",
           "request_export"]

#: the response header carrying the file's SHA-256 (hex); ``Repr-Digest`` has it too (RFC 9530)
CHECKSUM_HEADER = "X-Content-SHA256"


@dataclass(frozen=True)
class Download:
    """A file to send: its media type, its headers and its bytes (whole, or in chunks)."""

    media_type: str
    headers: dict[str, str]
    content: bytes | str = b""
    chunks: Iterator[bytes] = field(default_factory=lambda: iter(()), repr=False)


def _audit_apart(factory: sessionmaker[Session], actor: Actor, action: str, entity: str,
                 entity_id: int | None, after: dict[str, Any]) -> None:
    with factory() as w:
        audit.record(w, actor, action, entity, entity_id, None, after)
        w.commit()


def export_now(db: Session, factory: sessionmaker[Session], actor: Actor, flt: StudyFilter,
               fmt: str, signals: bool, max_samples: int) -> Download:
    """The study export built in ``db``'s read transaction: JSON, or the data package zip (with
    the signal files if ``signals``; 413 when they hold more than ``max_samples`` samples in
    all: that is a job's work, :func:`request_export`)."""
    tables = exports.collect(db, flt)
    if fmt == "json":
        data: bytes | str = exports.to_json(tables)
        media, name = "application/json", "gaitloop-study.json"
    else:
        todo = exports.signal_recordings(db, tables) if signals else []
        if (n := sum(size for _, _, size in todo)) > max_samples:
            raise DomainError(
                "too_large", f"{len(todo)} signal files of {n} samples are more than "
                             f"{max_samples} samples for a download in one request: start an "
                             "export job with POST /api/v1/study/exports (the study view's "
                             "'with signal files' button does)", "signals", status=413)
        data = exports.to_zip_bytes(db, tables, signals=signals)
        media, name = "application/zip", "gaitloop-study.zip"
    _audit_apart(factory, actor, "study.export", "study", None,
                 {"format": fmt, "signals": signals, **flt.to_dict()})
    return Download(media, {"Content-Disposition": f'attachment; filename="{name}"'}, data)


def request_export(db: Session, runner: jobs.JobRunner, actor: Actor, fmt: str, signals: bool,
                   date_from: str | None = None, date_to: str | None = None,
                   kind: str | None = None, subject: list[str] | None = None) -> Job:
    """Queue a ``study_export`` job (audited) for the study filter of ``GET /study/export``;
    signal files exist only in the zip (422 for ``json`` with ``signals``)."""
    if fmt == "json" and signals:
        raise DomainError("invalid", "signal files exist only in the zip: signals must be "
                                     "false for format json", "signals")
    flt = parse_filter(date_from, date_to, kind, subject)
    job = create_export(db, runner, actor.user_id, fmt, signals, flt)
    audit.record(db, actor, "study.export_requested", "study_export", job.params["export_id"],
                 None, {"job_id": job.id, **job.params})
    return job


def get_export(db: Session, export_id: int) -> dict[str, Any]:
    """One export as :func:`~gaitloop.exports.export_job.export_state` shows it, or 404."""
    found = list_exports(db, export_id=export_id)
    if not found:
        raise DomainError("not_found", f"export {export_id} not found", status=404)
    return found[0]


def open_download(db: Session, factory: sessionmaker[Session], actor: Actor,
                  export_id: int) -> Download:
    """A stored export's file, streamed one chunk per short read: 404, 410 once expired, 409
    while not ready. The audit entry is committed before the first byte."""
    row = db.get(StudyExport, export_id)
    if row is None:
        raise DomainError("not_found", f"export {export_id} not found", status=404)
    job = db.get(Job, row.job_id) if row.job_id is not None and row.sha256 is None else None
    status = export_status(row, job)
    if status == "expired":
        raise DomainError("expired", f"export {export_id} expired and is being removed; "
                                     "request a new one", status=410)
    if status != "ready":
        raise DomainError("not_ready", f"export {export_id} is {status}, not ready",
                          status=409)
    _audit_apart(factory, actor, "study.export_download", "study_export", row.id,
                 {"filename": row.filename, "format": row.format, "signals": row.signals,
                  "sha256": row.sha256, "size_bytes": row.size_bytes, **row.filter})
    assert row.sha256 is not None
    digest = base64.b64encode(bytes.fromhex(row.sha256)).decode()
    headers = {"Content-Disposition": f'attachment; filename="{row.filename}"',
               "Content-Length": str(row.size_bytes), CHECKSUM_HEADER: row.sha256,
               "Repr-Digest": f"sha-256=:{digest}:", "Cache-Control": "no-store"}
    media = "application/zip" if row.format == "zip" else "application/json"
    return Download(media, headers, chunks=iter_chunks(factory, row.id, row.n_chunks))
