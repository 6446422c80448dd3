"""The ``study_import`` job: a researcher's uploaded zip (manifest.csv + recordings) imported
outside the request, with progress by condition written.

:func:`create_import` stores the upload on a ``study_imports`` row and queues the job in the
caller's transaction. The job (:func:`run_import_job`) checks everything in a read session (with
progress per recording), then writes the study in one write transaction; a refused import stores
its problems on the row (nothing of the study is written), and the upload is cleared either way.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.db.base import utcnow
from gaitloop.db.engine import read_only
from gaitloop.db.models import Job, StudyImport, User
from gaitloop.errors import DomainError
from gaitloop.runtime import audit, jobs
from gaitloop.runtime.audit import Actor, NamedActor
from gaitloop.study.import_sources import source_from_zip
from gaitloop.study.manifest_import import StudyImportError, check_import, write_import

__all__ = ["KIND", "create_import", "get_import", "import_state", "list_imports",
           "on_import_failed", "run_import_job"]

KIND = "study_import"


def create_import(db: Session, runner: jobs.JobRunner, actor: Actor, filename: str,
                  upload: bytes, raters: dict[str, str]) -> tuple[StudyImport, Job]:
    """Store ``upload`` and queue its import (run once the caller commits); audited. An empty
    upload is a 422."""
    if not upload:
        raise DomainError("invalid", "the upload is empty", "body")
    user_id = actor.user_id
    row = StudyImport(filename=filename[:255], status="queued", upload=upload,
                      created_by_id=user_id)
    db.add(row)
    db.flush()
    job = jobs.create_job(db, runner, KIND, {"import_id": row.id, "raters": raters}, user_id)
    row.job_id = job.id
    audit.record(db, actor, "study.import_requested", "study_import", row.id, None,
                 {"filename": filename, "bytes": len(upload), "raters": raters,
                  "job_id": job.id})
    return row, job


def get_import(db: Session, import_id: int) -> dict[str, Any]:
    """One import as :func:`import_state` shows it, or 404."""
    row = db.get(StudyImport, import_id)
    if row is None:
        raise DomainError("not_found", f"no study import {import_id}", "import_id", status=404)
    return import_state(row, db.get(Job, row.job_id) if row.job_id else None)


def run_import_job(factory: sessionmaker[Session], job: Job, progress) -> dict[str, Any]:
    """Import the stored upload; a refusal is a result (``status: refused`` with the problems),
    not a failed job."""
    import_id = int(job.params["import_id"])
    with factory.begin() as db:
        row = db.get(StudyImport, import_id)
        if row is None or row.upload is None:
            raise ValueError(f"study import {import_id} has no stored upload")
        row.status = "running"
        data, filename, user_id = bytes(row.upload), row.filename, row.created_by_id
        username = db.scalar(select(User.username).where(User.id == user_id)) or "import"
    actor = NamedActor(username, user_id)
    try:
        source = source_from_zip(data, filename)
        with read_only(factory) as db:  # pass 1 reads only, so its progress rows can be written
            plan = check_import(db, source, raters=job.params.get("raters") or {},
                                progress=progress)
        progress(0.9, f"writing {len(plan.rows)} conditions")
        with factory.begin() as db:
            summary = write_import(db, actor, plan, record_as=db.get(StudyImport, import_id))
    except StudyImportError as exc:
        with factory.begin() as db:
            row = db.get(StudyImport, import_id)
            assert row is not None
            row.status, row.upload, row.finished_at = "refused", None, utcnow()
            row.problems = [p.to_json() for p in exc.problems]
        return {"import_id": import_id, "status": "refused", "problems": len(exc.problems)}
    return {"import_id": import_id, "status": "unchanged" if summary.unchanged else "imported",
            **summary.to_json()}


def on_import_failed(factory: sessionmaker[Session], job: Job) -> None:
    """The failure clean-up of ``study_import`` jobs (:data:`gaitloop.runtime.jobs.JOB_ON_FAILURE`),
    also when the worker died: the import is ``failed`` and its upload dropped (its write
    transaction, if it had begun, rolled back with the worker)."""
    import_id = job.params.get("import_id")
    with factory.begin() as db:
        row = db.get(StudyImport, int(import_id)) if import_id is not None else None
        if row is not None and row.status in ("queued", "running"):
            row.status, row.upload, row.finished_at = "failed", None, utcnow()


def import_state(row: StudyImport, job: Job | None) -> dict[str, Any]:
    """The import as the API shows it (its job's progress and message included)."""
    return {
        "id": row.id, "filename": row.filename, "status": row.status, "summary": row.summary,
        "problems": row.problems, "created_by_id": row.created_by_id,
        "created_at": row.created_at.isoformat() if row.created_at else None,
        "finished_at": row.finished_at.isoformat() if row.finished_at else None,
        "job": jobs.job_state(job) if job is not None else None,
    }


def list_imports(db: Session, limit: int = 100, offset: int = 0) -> list[dict[str, Any]]:
    rows = db.scalars(select(StudyImport).order_by(StudyImport.id.desc()).limit(limit)
                      .offset(offset)).all()
    return [import_state(r, db.get(Job, r.job_id) if r.job_id else None) for r in rows]
