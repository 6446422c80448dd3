"""Background jobs: rows in ``jobs`` with status and progress, run outside any request.

Runners: :class:`LocalJobRunner` (embedded deployment: a persistent pool of one ``spawn``ed worker
process — forking after cvxpy/Clarabel threads have started can hang children) and, on PostgreSQL,
:mod:`gaitloop.services.job_queue` (procrastinate: workers anywhere, each job taken exactly once).
Both call :func:`execute`, which dispatches by kind, reports progress into the row and the job's
event stream, and records success or the error. A failed job changes nothing else.
"""

from __future__ import annotations

import logging
import time
import traceback
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any, Protocol

from sqlalchemy.orm import Session, sessionmaker

from gaitloop.db.base import utcnow
from gaitloop.db.hooks import on_commit
from gaitloop.db.models import Job
from gaitloop.services import events

log = logging.getLogger("gaitloop.jobs")

__all__ = [
    "JOB_KINDS",
    "JobRunner",
    "LocalJobRunner",
    "Progress",
    "create_job",
    "execute",
    "job_state",
    "register_kind",
]

ProgressFn = Callable[[float, str], None]
JobHandler = Callable[[sessionmaker[Session], Job, ProgressFn], dict[str, Any]]
JOB_KINDS: dict[str, str] = {
    # kind → "module:function"; imported lazily inside the worker
    "train_model": "gaitloop.services.training:run_training_job",
    "evaluate": "gaitloop.services.evaluation_jobs:run_evaluation_job",
    "study_export": "gaitloop.services.export_jobs:run_export_job",
    "study_import": "gaitloop.services.study_import_jobs:run_import_job",
}


def register_kind(kind: str, target: str) -> None:
    JOB_KINDS[kind] = target


class JobRunner(Protocol):
    def submit(self, job_id: int) -> None: ...
    def close(self) -> None: ...


def job_state(job: Job) -> dict[str, Any]:
    return {
        "id": job.id,
        "kind": job.kind,
        "status": job.status,
        "progress": round(job.progress, 4),
        "message": job.message,
        "result": job.result,
        "error": job.error,
        "created_at": job.created_at.isoformat() if job.created_at else None,
        "started_at": job.started_at.isoformat() if job.started_at else None,
        "finished_at": job.finished_at.isoformat() if job.finished_at else None,
    }


def create_job(
    session: Session,
    runner: JobRunner,
    kind: str,
    params: dict[str, Any],
    created_by_id: int | None = None,
) -> Job:
    """Add a queued job; it is handed to ``runner`` once the caller's transaction commits."""
    if kind not in JOB_KINDS:
        raise ValueError(f"unknown job kind {kind!r}")
    job = Job(kind=kind, params=params, created_by_id=created_by_id, message="queued")
    session.add(job)
    session.flush()
    events.publish(session, events.job_stream(job.id), "job_progress", job_state(job))
    job_id = job.id
    on_commit(session, lambda: runner.submit(job_id))
    return job


class Progress:
    """Writes progress into the job row and its event stream, at most every ``min_interval_s``."""

    def __init__(
        self, factory: sessionmaker[Session], job_id: int, min_interval_s: float = 0.3
    ) -> None:
        self.factory = factory
        self.job_id = job_id
        self.min_interval_s = min_interval_s
        self._last = 0.0
        self._last_fraction = -1.0

    def __call__(self, fraction: float, message: str = "") -> None:
        fraction = min(max(float(fraction), 0.0), 1.0)
        now = time.monotonic()
        if now - self._last < self.min_interval_s and fraction < 1.0:
            return
        fraction = max(fraction, self._last_fraction)  # progress never goes backwards
        self._last, self._last_fraction = now, fraction
        with self.factory.begin() as session:
            job = session.get(Job, self.job_id)
            if job is None:
                return
            job.progress = fraction
            if message:
                job.message = message[:255]
            events.publish(session, events.job_stream(job.id), "job_progress", job_state(job))


def _handler(kind: str) -> JobHandler:
    import importlib

    module, func = JOB_KINDS[kind].split(":")
    return getattr(importlib.import_module(module), func)


def execute(factory: sessionmaker[Session], job_id: int) -> str:
    """Run one queued job to completion; returns its final status. Never raises for job errors."""
    with factory.begin() as session:
        job = session.get(Job, job_id)
        if job is None:
            log.warning("job %s does not exist", job_id)
            return "missing"
        if job.status != "queued":
            return job.status  # already taken (a runner must not run a job twice)
        job.status = "running"
        job.started_at = utcnow()
        job.message = "started"
        events.publish(session, events.job_stream(job.id), "job_progress", job_state(job))
        kind = job.kind
    progress = Progress(factory, job_id)
    try:
        with factory() as session:
            job = session.get(Job, job_id)
            assert job is not None
            session.expunge(job)
        result = _handler(kind)(factory, job, progress)
    except Exception as exc:  # noqa: BLE001 — the job fails, the service does not
        log.error("job %s (%s) failed: %s", job_id, kind, exc)
        detail = f"{type(exc).__name__}: {exc}"
        with factory.begin() as session:
            job = session.get(Job, job_id)
            assert job is not None
            job.status = "failed"
            job.error = detail[:4000]
            job.message = "failed"
            job.finished_at = utcnow()
            events.publish(session, events.job_stream(job.id), "job_progress", job_state(job))
        log.debug("job %s traceback:\n%s", job_id, traceback.format_exc())
        return "failed"
    with factory.begin() as session:
        job = session.get(Job, job_id)
        assert job is not None
        job.status = "succeeded"
        job.progress = 1.0
        job.result = result
        job.message = "done"
        job.finished_at = utcnow()
        events.publish(session, events.job_stream(job.id), "job_progress", job_state(job))
    return "succeeded"


def _run_in_worker(database_url: str, job_id: int) -> str:
    """Entry point inside a worker process: its own engine, nothing inherited."""
    from gaitloop.db.engine import make_engine, make_session_factory

    engine = make_engine(database_url)
    try:
        return execute(make_session_factory(engine), job_id)
    finally:
        engine.dispose()


class LocalJobRunner:
    """A persistent pool of spawned worker processes on this machine (default: one)."""

    def __init__(self, database_url: str, workers: int = 1) -> None:
        self.database_url = database_url
        self._pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
        self.futures: dict[int, Future[str]] = {}

    def submit(self, job_id: int) -> None:
        self.futures[job_id] = self._pool.submit(_run_in_worker, self.database_url, job_id)

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


class InlineJobRunner:
    """Runs the job in the calling thread's background thread (tests, CLI)."""

    def __init__(self, factory: sessionmaker[Session]) -> None:
        import threading

        self.factory = factory
        self.threads: list[threading.Thread] = []
        self._threading = threading

    def submit(self, job_id: int) -> None:
        t = self._threading.Thread(target=execute, args=(self.factory, job_id), daemon=True)
        self.threads.append(t)
        t.start()

    def join(self, timeout: float = 120.0) -> None:
        for t in self.threads:
            t.join(timeout)

    def close(self) -> None:
        self.join(5.0)
