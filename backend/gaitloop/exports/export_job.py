"""The ``study_export`` job: the study export (zip with signal files, or JSON) written outside the
request, with progress by signal files written, stored in the database for download.

:func:`create_export` adds the ``study_exports`` row and its job in the caller's transaction.
The job (:func:`run_export_job`, in a job worker) builds exactly what ``GET /study/export``
builds — :func:`gaitloop.exports.study_export.collect` and
:func:`~gaitloop.exports.study_export.write_zip` in one read transaction — into a local temporary
file (one recording's samples in memory at a time, not the whole zip), then copies it into the
database (:mod:`.export_store`). A failing job stores nothing downloadable, also when its
worker was killed: :func:`on_export_failed` (this kind's failure clean-up, run by whoever
notices the failure) removes whatever chunks it left.
"""

from __future__ import annotations

import tempfile
from datetime import datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.accounts.sign_in import aware
from gaitloop.db.base import utcnow
from gaitloop.db.engine import read_only
from gaitloop.db.models import Job, StudyExport, User
from gaitloop.exports import study_export as exports
from gaitloop.exports.export_store import TTL, discard, purge, store_file
from gaitloop.exports.study_tables import StudyFilter, parse_filter
from gaitloop.runtime import jobs

__all__ = ["KIND", "create_export", "export_state", "export_status", "filter_from_dict",
           "list_exports", "on_export_failed", "run_export_job"]

KIND = "study_export"
_MEDIA = {"zip": "application/zip", "json": "application/json"}


def filter_from_dict(d: dict[str, Any]) -> StudyFilter:
    """The inverse of :meth:`StudyFilter.to_dict` (full date-times, so no day is added)."""
    return parse_filter(d.get("date_from"), d.get("date_to"), d.get("kind"),
                        d.get("subjects") or ())


def create_export(db: Session, runner: jobs.JobRunner, user_id: int | None, fmt: str,
                  signals: bool, flt: StudyFilter) -> Job:
    """Add an export row and its queued job (run once the caller commits); returns the job,
    whose ``params["export_id"]`` names the export."""
    if fmt not in _MEDIA:
        raise ValueError(f"format must be zip or json, not {fmt!r}")
    signals = signals and fmt == "zip"
    row = StudyExport(format=fmt, signals=signals, filter=flt.to_dict(), filename="",
                      expires_at=utcnow() + TTL, created_by_id=user_id)
    db.add(row)
    db.flush()
    row.filename = f"gaitloop-study{'-signals' if signals else ''}-{row.id}.{fmt}"
    params = {"export_id": row.id, "format": fmt, "signals": signals, "filter": flt.to_dict(),
              "filename": row.filename}
    job = jobs.create_job(db, runner, KIND, params, user_id)
    row.job_id = job.id
    return job


def run_export_job(factory: sessionmaker[Session], job: Job, progress) -> dict[str, Any]:
    """Build the export into a temporary file, then store it; progress 0.02–0.94 by signal
    files written (of those the zip will hold), 0.95–1 for storing."""
    params = dict(job.params)
    export_id = int(params["export_id"])
    purge(factory)
    fmt, signals = params["format"], bool(params["signals"])
    flt = filter_from_dict(params["filter"])
    progress(0.01, "reading the study tables")
    with tempfile.TemporaryFile(prefix="gaitloop-export-") as tmp:
        with read_only(factory) as db:
            tables = exports.collect(db, flt)
            if fmt == "json":
                tmp.write(exports.to_json(tables).encode("utf-8"))
                names: list[str] = []
            else:
                progress(0.02, "writing the tables" if not signals else "writing signal files")
                names = exports.write_zip(
                    db, tables, tmp, signals=signals,
                    progress=lambda done, total: progress(
                        0.02 + 0.92 * done / total, f"{done} of {total} signal files written"))
        size = tmp.tell()
        progress(0.95, f"storing {size / 2**20:.1f} MiB")
        tmp.seek(0)
        stored = store_file(factory, export_id, tmp, len(names) if signals else None)
    return {"export_id": export_id, "filename": params.get("filename"),
            "sha256": stored.sha256, "size_bytes": stored.size_bytes,
            "n_signals": len(names) if signals else None,
            "download": f"/api/v1/study/exports/{export_id}/download"}


def on_export_failed(factory: sessionmaker[Session], job: Job) -> None:
    """The failure clean-up of ``study_export`` jobs (:data:`gaitloop.runtime.jobs.JOB_ON_FAILURE`):
    the export keeps no chunks and no checksum, so nothing of it is downloadable."""
    export_id = job.params.get("export_id")
    if export_id is not None:
        discard(factory, int(export_id))


def export_status(row: StudyExport, job: Job | None, now: datetime | None = None) -> str:
    """ready | expired once stored; otherwise the job's status (failed if it vanished or
    succeeded without storing)."""
    now = now or utcnow()
    if row.sha256 is not None:
        return "expired" if aware(row.expires_at) <= now else "ready"
    if job is None or job.status in ("succeeded", "cancelled"):
        return "failed"
    return job.status


def export_state(row: StudyExport, job: Job | None, created_by: str | None) -> dict[str, Any]:
    """The export as the API shows it (the job's progress, message and error included)."""
    status = export_status(row, job)
    return {
        "id": row.id, "status": status, "format": row.format, "signals": row.signals,
        "filter": row.filter, "filename": row.filename, "media_type": _MEDIA[row.format],
        "sha256": row.sha256, "size_bytes": row.size_bytes, "n_signals": row.n_signals,
        "created_by_id": row.created_by_id, "created_by": created_by,
        "created_at": aware(row.created_at).isoformat(),
        "ready_at": aware(row.ready_at).isoformat() if row.ready_at else None,
        "expires_at": aware(row.expires_at).isoformat(),
        "job": jobs.job_state(job) if job is not None else None,
        "download": f"/api/v1/study/exports/{row.id}/download" if status == "ready" else None,
    }


def list_exports(db: Session, limit: int = 100, offset: int = 0,
                 export_id: int | None = None) -> list[dict[str, Any]]:
    """Exports newest first (or the one ``export_id``), with their jobs and requesters."""
    q = (select(StudyExport, Job, User.username)
         .outerjoin(Job, Job.id == StudyExport.job_id)
         .outerjoin(User, User.id == StudyExport.created_by_id)
         .order_by(StudyExport.id.desc()).limit(limit).offset(offset))
    if export_id is not None:
        q = q.where(StudyExport.id == export_id)
    return [export_state(row, job, name) for row, job, name in db.execute(q)]
