"""Background jobs: rows in ``jobs`` with status and progress, run outside any request.

Runners: :class:`LocalJobRunner` (embedded deployment: a supervised pool of one ``spawn``ed
worker process — forking after cvxpy/Clarabel threads have started can hang children) and, on
PostgreSQL, :mod:`gaitloop.runtime.job_queue` (procrastinate: workers anywhere, each job taken
exactly once). Both call :func:`execute`, which claims the row (``queued`` → ``running`` in one
conditional UPDATE, recording the worker process in ``jobs.worker``), dispatches by kind, reports
progress into the row and the job's event stream, and records success or the error. A failed job
changes nothing else (a kind may register a clean-up for its failures, see :func:`register_kind`).

A job whose worker died (``kill -9``, out of memory) cannot record its own failure. The
stalled-job sweep (:func:`sweep_stalled`) finds ``running`` rows whose worker process no longer
exists and fails them with :data:`STALLED_ERROR`, and submits ``queued`` rows nobody holds again.
"""

from __future__ import annotations

import logging
import os
import queue
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Collection
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from datetime import timedelta
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Protocol, cast

from sqlalchemy import CursorResult, select, update
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.db.base import utcnow
from gaitloop.db.engine import make_engine, make_session_factory, read_only
from gaitloop.db.hooks import on_commit
from gaitloop.db.models import Job
from gaitloop.runtime import events

log = logging.getLogger("gaitloop.jobs")

__all__ = [
    "JOB_KINDS",
    "SHUTDOWN_ERROR",
    "STALLED_ERROR",
    "JobRunner",
    "LocalJobRunner",
    "Progress",
    "Swept",
    "create_job",
    "execute",
    "fail_stalled",
    "job_state",
    "register_kind",
    "sweep_stalled",
    "worker_alive",
    "worker_identity",
]

STALLED_ERROR = ("the job worker stopped (killed or out of memory) while running this job; "
                 "run it again")
SHUTDOWN_ERROR = "the app stopped while this job was running; run it again"

ProgressFn = Callable[[float, str], None]
JobHandler = Callable[[sessionmaker[Session], Job, ProgressFn], dict[str, Any]]
JOB_KINDS: dict[str, str] = {
    # kind → "module:function"; imported lazily inside the worker
    "train_model": "gaitloop.learning.training:run_training_job",
    "evaluate": "gaitloop.learning.evaluation_job:run_evaluation_job",
    "study_export": "gaitloop.exports.export_job:run_export_job",
    "study_import": "gaitloop.study.import_job:run_import_job",
}
JOB_ON_FAILURE: dict[str, str] = {
    # kind → "module:function(factory, job)": undoes a failed job's partial work, whether the
    # job raised or its worker died (then it runs in whichever process noticed)
    "study_export": "gaitloop.exports.export_job:on_export_failed",
    "study_import": "gaitloop.study.import_job:on_import_failed",
}


def register_kind(kind: str, target: str, on_failure: str | None = None) -> None:
    """Add a job kind (``"module:function"``, imported in the worker); ``on_failure`` likewise
    names a clean-up called with ``(factory, job)`` after a job of this kind failed."""
    JOB_KINDS[kind] = target
    if on_failure:
        JOB_ON_FAILURE[kind] = on_failure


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


def _resolve(target: str) -> Callable[..., Any]:
    import importlib

    module, func = target.split(":")
    return getattr(importlib.import_module(module), func)


def _handler(kind: str) -> JobHandler:
    return _resolve(JOB_KINDS[kind])


# --- which process runs a job ----------------------------------------------------------------

_HOST = socket.gethostname()
_HAS_PROC = Path("/proc/self/stat").exists()


def _process_start(pid: int) -> str | None:
    """The process's start time (clock ticks since boot, from ``/proc``), ``"-"`` where there is
    no ``/proc``, or None if no such process runs (a zombie counts as gone)."""
    if not _HAS_PROC:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return None
        except PermissionError:
            pass
        return "-"
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    fields = stat[stat.rindex(")") + 2:].split()  # from field 3 (state) on; comm may hold spaces
    if fields[0] in ("Z", "X"):
        return None
    return fields[19]  # field 22, starttime


def worker_identity(pid: int | None = None) -> str:
    """``host:pid:start`` of a process (default: this one). The start time tells a reused pid
    (a restarted container numbers its processes alike) from the process that took the job."""
    pid = pid or os.getpid()
    return f"{_HOST}:{pid}:{_process_start(pid) or '-'}"[:128]


def worker_alive(identity: str | None) -> bool | None:
    """Whether the worker named by :func:`worker_identity` still runs: None if it ran on another
    host (this process cannot tell), False if it is gone or no worker was recorded."""
    if not identity:
        return False
    try:
        host, pid, start = identity.rsplit(":", 2)
        pid_n = int(pid)
    except ValueError:
        return False
    if host != _HOST:
        return None
    now = _process_start(pid_n)
    return now is not None and (start == "-" or now == "-" or now == start)


# --- outcomes --------------------------------------------------------------------------------

def _mark_failed(session: Session, job: Job, error: str) -> None:
    job.status = "failed"
    job.error = error[:4000]
    job.message = "failed"
    job.finished_at = utcnow()
    events.publish(session, events.job_stream(job.id), "job_progress", job_state(job))


def _after_failure(factory: sessionmaker[Session], job_id: int, kind: str) -> None:
    """The kind's clean-up (:data:`JOB_ON_FAILURE`); its own errors are logged, not raised."""
    target = JOB_ON_FAILURE.get(kind)
    if target is None:
        return
    try:
        with factory() as session:
            job = session.get(Job, job_id)
            if job is None:
                return
            session.expunge(job)
        _resolve(target)(factory, job)
    except Exception:  # a clean-up must not hide the job's own failure
        log.exception("clean-up after failed job %s (%s) failed", job_id, kind)


def fail_stalled(factory: sessionmaker[Session], job_id: int, error: str = STALLED_ERROR,
                 worker: str | None = None) -> bool:
    """Fail a ``running`` job whose worker is gone (still run by ``worker``, if given), then run
    its kind's clean-up; False if the job meanwhile finished or moved on."""
    with factory.begin() as session:
        job = session.get(Job, job_id, with_for_update=True)
        if job is None or job.status != "running" or (worker is not None and job.worker != worker):
            return False
        _mark_failed(session, job, error)
        kind = job.kind
    log.warning("job %s (%s) failed: %s", job_id, kind, error)
    _after_failure(factory, job_id, kind)
    return True


@dataclass
class Swept:
    """What one :func:`sweep_stalled` did."""

    failed: list[int] = field(default_factory=list)
    resubmitted: list[int] = field(default_factory=list)


def sweep_stalled(
    factory: sessionmaker[Session],
    submit: Callable[[int], None] | None,
    held: Collection[int] = (),
    queued_grace_s: float = 0.0,
    error: str = STALLED_ERROR,
) -> Swept:
    """Fail ``running`` jobs whose worker process is gone (:func:`worker_alive` is False; jobs of
    workers on other hosts are left alone), and pass ``queued`` jobs not in ``held`` and older
    than ``queued_grace_s`` to ``submit`` (if given). Submitting a job twice is harmless:
    :func:`execute` claims a row at most once."""
    cutoff = utcnow() - timedelta(seconds=queued_grace_s)
    with read_only(factory) as session:
        running = session.execute(
            select(Job.id, Job.worker).where(Job.status == "running").order_by(Job.id)).all()
        waiting = list(session.scalars(select(Job.id).where(
            Job.status == "queued", Job.created_at <= cutoff).order_by(Job.id)))
    done = Swept()
    for job_id, worker in running:
        if worker_alive(worker) is False and fail_stalled(factory, job_id, error, worker):
            done.failed.append(job_id)
    if submit is not None:
        for job_id in waiting:
            if job_id not in held:
                submit(job_id)
                done.resubmitted.append(job_id)
    return done


def execute(factory: sessionmaker[Session], job_id: int) -> str:
    """Run one queued job to completion; returns its final status. Never raises for job errors."""
    with factory.begin() as session:
        claimed = cast(CursorResult[Any], session.execute(  # an UPDATE: a cursor result
            update(Job).where(Job.id == job_id, Job.status == "queued")
            .values(status="running", started_at=utcnow(), message="started",
                    worker=worker_identity())
            .execution_options(synchronize_session=False))).rowcount
        job = session.get(Job, job_id)
        if job is None:
            log.warning("job %s does not exist", job_id)
            return "missing"
        if not claimed:
            return job.status  # already taken (a runner must not run a job twice)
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
            _mark_failed(session, job, detail)
        log.debug("job %s traceback:\n%s", job_id, traceback.format_exc())
        _after_failure(factory, job_id, kind)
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


def _run_in_worker(database_url: str, job_id: int, kinds: dict[str, str] | None = None,
                   on_failure: dict[str, str] | None = None) -> str:
    """Entry point inside a worker process: its own engine, nothing inherited (``kinds`` and
    ``on_failure``: kinds registered at run time in the parent, which a spawned child lacks)."""

    JOB_KINDS.update(kinds or {})
    JOB_ON_FAILURE.update(on_failure or {})
    engine = make_engine(database_url)
    try:
        return execute(make_session_factory(engine), job_id)
    finally:
        engine.dispose()


PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_parent(parent_pid: int, poll_s: float = 1.0) -> None:
    """Worker initializer: end this process when the app process ends, however it ends.

    On Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` has the kernel kill us at once when the parent
    thread that spawned us exits (the runner spawns from its supervisor thread, which lives as
    long as the runner). Everywhere, a daemon thread also exits when our parent pid changes
    (reparented to init or a subreaper). Ctrl-C in a terminal goes to the whole process group:
    the worker ignores SIGINT and leaves its lifetime to the app (:meth:`LocalJobRunner.close`).
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover — no libc prctl: the thread below
            pass
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="gaitloop-parent-watch", daemon=True).start()


class LocalJobRunner:
    """A supervised pool of spawned worker processes on this machine (default: one).

    One supervisor thread owns the pool: :meth:`submit` only hands it the job id. It

    * sweeps stalled jobs at start-up and every ``sweep_interval_s`` (:func:`sweep_stalled`:
      ``running`` rows whose worker is gone are failed, ``queued`` rows nobody holds are
      submitted, those of the last ``queued_grace_s`` excepted at the periodic sweep: their
      creator's own submit is probably on its way);
    * replaces a broken pool (a worker died: ``BrokenProcessPool``), ends its other workers and
      sweeps at once, which fails the job that was running and submits the queued ones again;
    * spawns every worker, so that ``PR_SET_PDEATHSIG`` (tied to the spawning *thread*) fires
      only when the app goes (:func:`_die_with_parent`).

    The job that was running when its worker died is **failed** with :data:`STALLED_ERROR`, not
    re-queued: a job that took its worker down (out of memory, a crash in native code) would
    most likely take the next one down too, and over and over again with every restart; the
    kinds are not all safe to run twice (training adds a model version); and the user sees
    what happened and can run it again with one click. :meth:`close` (the app's shutdown) ends
    the workers too and fails their jobs with :data:`SHUTDOWN_ERROR`; queued jobs stay queued
    and run after the next start.
    """

    def __init__(self, database_url: str, workers: int = 1, sweep_interval_s: float = 60.0,
                 queued_grace_s: float = 30.0) -> None:

        self.database_url = database_url
        self.workers = workers
        self.sweep_interval_s = sweep_interval_s
        self.queued_grace_s = queued_grace_s
        self.restarts = 0  # pools replaced after a worker died
        self.futures: dict[int, Future[str]] = {}
        self._engine = make_engine(database_url)
        self._factory = make_session_factory(self._engine)
        self._inbox: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._pool: ProcessPoolExecutor | None = None
        self._generation = 0
        self._procs: dict[int, Any] = {}  # pid → multiprocessing.Process of the current pool
        self._ready = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._supervise, name="gaitloop-job-supervisor",
                                        daemon=True)
        self._thread.start()

    # --- the app's side ---

    def submit(self, job_id: int) -> None:
        self._inbox.put(("submit", job_id))

    def sweep(self) -> None:
        """Ask for a sweep now (it runs in the supervisor thread)."""
        self._inbox.put(("sweep", None))

    def wait_ready(self, timeout: float = 30.0) -> bool:
        """True once the start-up sweep ran."""
        return self._ready.wait(timeout)

    def worker_pids(self) -> list[int]:
        return list(self._procs)

    def close(self, timeout: float = 30.0) -> None:
        """End the supervisor and the workers (SIGTERM, then SIGKILL after 5 s)."""
        if self._closed:
            return
        self._closed = True
        self._inbox.put(("close", None))
        self._thread.join(timeout)
        if self._thread.is_alive():  # stuck (a locked database?): end the workers from here
            log.error("the job supervisor did not stop within %s s", timeout)
            self._end_workers(dict(self._procs))
        self._engine.dispose()

    # --- the supervisor thread ---

    def _supervise(self) -> None:
        self._guarded(self._new_pool)
        self._guarded(self._sweep, 0.0)
        self._ready.set()
        next_sweep = time.monotonic() + self.sweep_interval_s
        while True:
            try:
                op, arg = self._inbox.get(timeout=max(0.0, next_sweep - time.monotonic()))
            except queue.Empty:
                op, arg = "sweep", None
            if op == "close":
                self._guarded(self._shutdown)
                return
            if op == "submit":
                self._guarded(self._submit, arg)
            elif op == "broken" and arg == self._generation:
                self._guarded(self._replace_pool)
            elif op == "sweep":
                self._guarded(self._sweep, self.queued_grace_s)
                next_sweep = time.monotonic() + self.sweep_interval_s

    @staticmethod
    def _guarded(step: Callable[..., None], *args: Any) -> None:
        try:
            step(*args)
        except Exception:  # the supervisor outlives any one failure
            log.exception("job supervisor: %s failed", getattr(step, "__name__", "a step"))

    def _new_pool(self) -> None:
        self._generation += 1
        self._pool = ProcessPoolExecutor(
            max_workers=self.workers, mp_context=get_context("spawn"),
            initializer=_die_with_parent, initargs=(os.getpid(),))
        self._procs = {}

    def _broken(self) -> bool:
        if self._pool is None or getattr(self._pool, "_broken", False):
            return True
        return any(p.exitcode is not None for p in self._procs.values())

    def _submit(self, job_id: int) -> None:
        if self._broken():
            self._replace_pool()  # its sweep submits every queued job, this one included
            return
        self._pool_submit(job_id)

    def _pool_submit(self, job_id: int) -> None:
        assert self._pool is not None
        generation = self._generation
        try:
            future = self._pool.submit(_run_in_worker, self.database_url, job_id,
                                       dict(JOB_KINDS), dict(JOB_ON_FAILURE))
        except BrokenProcessPool:
            self._inbox.put(("broken", generation))
            return
        # the executor's own table of its processes (private, but the only way to learn them)
        self._procs = dict(getattr(self._pool, "_processes", None) or {})
        self.futures[job_id] = future

        def done(f: Future[str]) -> None:
            if not f.cancelled() and isinstance(f.exception(), BrokenProcessPool):
                self._inbox.put(("broken", generation))

        future.add_done_callback(done)

    def _replace_pool(self) -> None:
        log.error("a job worker died; starting a new one")
        old, procs = self._pool, dict(self._procs)
        if old is not None:
            old.shutdown(wait=False, cancel_futures=True)
        self._end_workers(procs)
        self.futures.clear()
        self.restarts += 1
        self._new_pool()
        self._sweep(grace_s=0.0)

    def _sweep(self, grace_s: float) -> None:
        if self._broken() and self._pool is not None and self._procs:
            self._replace_pool()  # sweeps itself
            return
        self.futures = {i: f for i, f in self.futures.items() if not f.done()}
        swept = sweep_stalled(self._factory, self._pool_submit, held=set(self.futures),
                              queued_grace_s=grace_s)
        if swept.failed or swept.resubmitted:
            log.warning("job sweep: failed %s (worker gone), submitted %s again",
                        swept.failed, swept.resubmitted)

    def _end_workers(self, procs: dict[int, Any], grace_s: float = 5.0) -> None:
        for p in procs.values():
            if p.exitcode is None:
                p.terminate()
        deadline = time.monotonic() + grace_s
        for p in procs.values():
            p.join(max(0.0, deadline - time.monotonic()))
            if p.exitcode is None:
                p.kill()
                p.join(1.0)

    def _shutdown(self) -> None:
        procs = dict(self._procs)
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
        self._end_workers(procs)
        self._pool = None
        # their jobs cannot finish now: say so rather than leave them running until a restart
        sweep_stalled(self._factory, None, error=SHUTDOWN_ERROR)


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
