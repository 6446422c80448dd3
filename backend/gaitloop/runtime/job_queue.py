"""Jobs on PostgreSQL through procrastinate: deferred by any app worker, run by ``gaitloop worker``
processes anywhere, each job fetched by exactly one worker (row locks in procrastinate's queue).

Why procrastinate: it is a maintained PostgreSQL-native queue, so a clinic that already runs
PostgreSQL needs no broker; it uses LISTEN/NOTIFY for low latency and polling as a fallback.
Our own ``jobs`` row stays the record users see (status, progress, result, error);
:func:`gaitloop.runtime.jobs.execute` refuses to run a job that is not ``queued``, a second guard
against double execution.

Stalled jobs: procrastinate detects them but does not act on them. A worker sends a heartbeat
every 10 s, workers silent for 30 s are pruned, and :meth:`JobManager.get_stalled_jobs` lists
the ``doing`` jobs of pruned or silent workers. Its documentation leaves retrying them to a
periodic task of the application; ours is :func:`sweep_stalled_jobs` (every minute, in whichever
``gaitloop worker`` takes it; see :func:`recover_stalled`).
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass, field

import procrastinate
import procrastinate.schema
from procrastinate.jobs import Job as QueueJob
from procrastinate.jobs import Status

from gaitloop.db.engine import conninfo, make_engine, make_session_factory
from gaitloop.db.models import Job
from gaitloop.db.queue_schema import apply_schema
from gaitloop.runtime import jobs
from gaitloop.runtime.jobs import _run_in_worker

__all__ = ["QUEUE", "TASK_NAME", "ProcrastinateRunner", "Recovered", "apply_schema", "blueprint",
           "make_app", "recover_stalled"]

log = logging.getLogger("gaitloop.jobs")

QUEUE = "gaitloop-jobs"
TASK_NAME = "gaitloop.run_job"
SWEEP_TASK_NAME = "gaitloop.sweep_stalled"
RUN_TASK = f"gaitloop:{TASK_NAME}"  # its name once the blueprint is added under "gaitloop"
STALLED_AFTER_S = 30.0  # a worker silent this long is stalled (procrastinate's worker default)
ORPHAN_GRACE_S = 300.0  # a queued row this old with nothing in the queue lost its defer
blueprint = procrastinate.Blueprint()
_database_url: dict[str, str] = {}


@blueprint.task(name=TASK_NAME, queue=QUEUE)
def run_job(job_id: int) -> str:
    """A procrastinate task: run one gaitloop job in this worker process."""

    return _run_in_worker(_database_url["url"], job_id)


@dataclass
class Recovered:
    """What :func:`recover_stalled` did (gaitloop job ids)."""

    failed: list[int] = field(default_factory=list)  # running when their worker stalled
    retried: list[int] = field(default_factory=list)  # fetched but not yet started: run again
    deferred: list[int] = field(default_factory=list)  # queued rows nothing in the queue held


def _job_id(j: QueueJob) -> int:
    """Our ``jobs`` row id that a queue job carries (its ``job_id`` argument)."""
    value = j.task_kwargs["job_id"]
    if not isinstance(value, (int, float, str)):
        raise TypeError(f"queue job {j.id}: job_id {value!r} is not a row id")
    return int(value)


def _settle(database_url: str, stalled: dict[int, int], live: set[int]) -> tuple[
        Recovered, dict[int, str]]:
    """The database side of :func:`recover_stalled` (synchronous, run in a thread)."""

    engine = make_engine(database_url, pool_size=1, max_overflow=1)
    factory = make_session_factory(engine)
    done, finish = Recovered(), {}
    try:
        for queue_id, job_id in stalled.items():
            with factory() as session:
                job = session.get(Job, job_id)
                status = job.status if job is not None else "missing"
            if status == "queued":
                done.retried.append(job_id)
                finish[queue_id] = "retry"
                continue
            if status == "running" and jobs.fail_stalled(factory, job_id):
                done.failed.append(job_id)
                status = "failed"
            finish[queue_id] = "succeeded" if status == "succeeded" else "failed"
        swept = jobs.sweep_stalled(factory, done.deferred.append, held=live,
                                   queued_grace_s=ORPHAN_GRACE_S)
        done.failed.extend(i for i in swept.failed if i not in done.failed)
    finally:
        engine.dispose()
    return done, finish


async def recover_stalled(app: procrastinate.App, database_url: str) -> Recovered:
    """Settle the jobs of stalled workers, and queued jobs the queue lost.

    * A stalled queue job whose gaitloop row is ``running`` fails, as in the embedded runner
      (:data:`gaitloop.runtime.jobs.STALLED_ERROR`; see :class:`~gaitloop.runtime.jobs.
      LocalJobRunner` for why not re-run), and its queue job is finished as failed.
    * One whose row is still ``queued`` (its worker died between fetching and starting) is
      retried: nothing of it ran.
    * A row ``queued`` for :data:`ORPHAN_GRACE_S` with no queue job (the app died between its
      commit and the defer) is deferred again.
    """
    stalled = {j.id: j for j in await app.job_manager.get_stalled_jobs(
        queue=QUEUE, task_name=RUN_TASK, seconds_since_heartbeat=STALLED_AFTER_S)}
    by_id = {qid: _job_id(j) for qid, j in stalled.items()
             if qid is not None and "job_id" in j.task_kwargs}
    live: set[int] = set()
    for state in (Status.TODO, Status.DOING):
        for j in await app.job_manager.list_jobs_async(task=RUN_TASK, status=state.value):
            if "job_id" in j.task_kwargs and j.id not in by_id:
                live.add(_job_id(j))
    done, finish = await asyncio.to_thread(_settle, database_url, by_id, live)
    for queue_id, outcome in finish.items():
        job: QueueJob = stalled[queue_id]
        if outcome == "retry":
            await app.job_manager.retry_job(job)
        else:
            await app.job_manager.finish_job(job, Status(outcome), delete_job=False)
    for job_id in done.deferred:
        await app.configure_task(RUN_TASK, queue=QUEUE).defer_async(job_id=job_id)
    if done.failed or done.retried or done.deferred:
        log.warning("stalled jobs: failed %s, retried %s, deferred again %s",
                    done.failed, done.retried, done.deferred)
    return done


@blueprint.periodic(cron="* * * * *")
@blueprint.task(name=SWEEP_TASK_NAME, queue=QUEUE, lock=SWEEP_TASK_NAME, pass_context=True)
async def sweep_stalled_jobs(context: procrastinate.JobContext, timestamp: int) -> dict[str, int]:
    """Every minute, in one of the workers: :func:`recover_stalled`."""
    assert context.app is not None
    done = await recover_stalled(context.app, _database_url["url"])
    return {"failed": len(done.failed), "retried": len(done.retried),
            "deferred": len(done.deferred)}


def make_app(database_url: str) -> procrastinate.App:
    """A procrastinate app on the gaitloop database (not opened)."""
    _database_url["url"] = database_url
    app = procrastinate.App(
        connector=procrastinate.PsycopgConnector(conninfo=conninfo(database_url))
    )
    app.add_tasks_from(blueprint, namespace="gaitloop")  # task name: gaitloop:gaitloop.run_job
    return app


class ProcrastinateRunner:
    """Defers jobs into procrastinate's queue (from the app workers)."""

    def __init__(self, database_url: str) -> None:
        self.app = make_app(database_url)
        self.app.open()

    def submit(self, job_id: int) -> None:
        # by its registered name and on its own queue (a bare name would go to "default")
        self.app.configure_task(RUN_TASK, queue=QUEUE).defer(job_id=job_id)

    def close(self) -> None:
        self.app.close()
