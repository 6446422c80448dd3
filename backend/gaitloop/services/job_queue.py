"""Jobs on PostgreSQL through procrastinate: deferred by any app worker, run by ``gaitloop worker``
processes anywhere, each job fetched by exactly one worker (row locks in procrastinate's queue).

Why procrastinate: it is a maintained PostgreSQL-native queue, so a clinic that already runs
PostgreSQL needs no broker; it uses LISTEN/NOTIFY for low latency and polling as a fallback.
Our own ``jobs`` row stays the record users see (status, progress, result, error);
:func:`gaitloop.services.jobs.execute` refuses to run a job that is not ``queued``, a second guard
against double execution.
"""

from __future__ import annotations

import procrastinate
import procrastinate.schema

from gaitloop.services.pg_bus import conninfo

__all__ = ["QUEUE", "TASK_NAME", "ProcrastinateRunner", "apply_schema", "blueprint", "make_app"]

QUEUE = "gaitloop-jobs"
TASK_NAME = "gaitloop.run_job"
blueprint = procrastinate.Blueprint()
_database_url: dict[str, str] = {}


@blueprint.task(name=TASK_NAME, queue=QUEUE)
def run_job(job_id: int) -> str:
    """A procrastinate task: run one gaitloop job in this worker process."""
    from gaitloop.services.jobs import _run_in_worker

    return _run_in_worker(_database_url["url"], job_id)


def make_app(database_url: str) -> procrastinate.App:
    """A procrastinate app on the gaitloop database (not opened)."""
    _database_url["url"] = database_url
    app = procrastinate.App(
        connector=procrastinate.PsycopgConnector(conninfo=conninfo(database_url))
    )
    app.add_tasks_from(blueprint, namespace="gaitloop")  # task name: gaitloop:gaitloop.run_job
    return app


_SCHEMA_LOCK = 0x6A71_0001  # pg_advisory_lock key: one process applies the schema at a time


def apply_schema(database_url: str) -> bool:
    """Create procrastinate's tables if they are missing; True if this call applied them.

    Safe to call from several processes at once (an advisory lock serialises them).
    """
    import psycopg

    with psycopg.connect(conninfo(database_url), autocommit=True) as conn:
        conn.execute("SELECT pg_advisory_lock(%s)", (_SCHEMA_LOCK,))
        try:
            exists = conn.execute(
                "SELECT to_regclass('procrastinate_jobs') IS NOT NULL").fetchone()
            if exists and exists[0]:
                return False
            conn.execute(procrastinate.schema.SchemaManager.get_schema())
            return True
        finally:
            conn.execute("SELECT pg_advisory_unlock(%s)", (_SCHEMA_LOCK,))


class ProcrastinateRunner:
    """Defers jobs into procrastinate's queue (from the app workers)."""

    def __init__(self, database_url: str) -> None:
        self.app = make_app(database_url)
        self.app.open()

    def submit(self, job_id: int) -> None:
        # by its registered name and on its own queue (a bare name would go to "default")
        self.app.configure_task(f"gaitloop:{TASK_NAME}", queue=QUEUE).defer(job_id=job_id)

    def close(self) -> None:
        self.app.close()
