"""Jobs survive a dead worker (issue 22 item 1): the embedded runner's real spawned worker is
killed with SIGKILL mid-job; stalled rows are swept; the worker ends with its app.

The runner tests commit for real, each on its own copy of a migrated SQLite file; the sweep's
own tests run on every backend inside the rolled-back test transaction.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import func, insert, select
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.db import migrate
from gaitloop.db.engine import make_engine, make_session_factory
from gaitloop.db.models import Job, StudyExport, StudyExportChunk
from gaitloop.exports import export_job as export_jobs
from gaitloop.exports.study_tables import parse_filter
from gaitloop.runtime import jobs
from tests.api import job_worker_helpers as helpers
from tests.api.job_worker_helpers import wait_for

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _block_kind(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(jobs.JOB_KINDS, helpers.KIND, f"{helpers.__name__}:block")


@pytest.fixture(scope="module")
def template_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("template") / "jobs.db"
    migrate.upgrade(f"sqlite:///{path}")
    return path


@pytest.fixture
def db_url(template_db: Path, tmp_path: Path) -> str:
    path = tmp_path / "jobs.db"
    shutil.copy(template_db, path)
    return f"sqlite:///{path}"


@pytest.fixture
def factory(db_url: str) -> Iterator[sessionmaker[Session]]:
    engine = make_engine(db_url)
    yield make_session_factory(engine)
    engine.dispose()


@pytest.fixture
def runner(db_url: str) -> Iterator[jobs.LocalJobRunner]:
    r = jobs.LocalJobRunner(db_url)
    assert r.wait_ready()
    yield r
    r.close()


def _submit(factory: sessionmaker[Session], runner: jobs.JobRunner, where: Path,
            released: bool = False) -> int:
    with factory.begin() as db:
        job_id = jobs.create_job(db, runner, helpers.KIND, {"dir": str(where)}).id
    if released:
        (where / f"release-{job_id}").touch()
    return job_id


def _job(factory: sessionmaker[Session], job_id: int) -> Job:
    with factory() as db:
        job = db.get(Job, job_id)
        assert job is not None
        db.expunge(job)
        return job


def _status_is(factory: sessionmaker[Session], job_id: int, status: str):  # type: ignore[no-untyped-def]
    return lambda: _job(factory, job_id).status == status


def _started_pid(where: Path, job_id: int, timeout_s: float = 60.0) -> int:
    started = where / f"started-{job_id}"
    wait_for(started.exists, timeout_s, f"job {job_id} started in a worker")
    return int(started.read_text())


def _dead_identity() -> str:
    """The identity of a process that ran and is gone."""
    proc = subprocess.Popen([sys.executable, "-c", "import sys; sys.stdin.read()"],
                            stdin=subprocess.PIPE)
    identity = jobs.worker_identity(proc.pid)
    proc.communicate(b"")
    assert jobs.worker_alive(identity) is False
    return identity


# --- the supervised runner -------------------------------------------------------------------

def test_kill_9_of_the_worker_fails_its_job_and_later_jobs_run(
    runner: jobs.LocalJobRunner, factory: sessionmaker[Session], tmp_path: Path
) -> None:
    running = _submit(factory, runner, tmp_path)
    pid = _started_pid(tmp_path, running)
    assert pid in runner.worker_pids() and pid != os.getpid()
    row = _job(factory, running)
    assert row.status == "running" and row.worker == jobs.worker_identity(pid)
    waiting = _submit(factory, runner, tmp_path, released=True)  # queued behind it, in the pool

    os.kill(pid, signal.SIGKILL)

    wait_for(_status_is(factory, running, "failed"), 60, "the killed job failed")
    failed = _job(factory, running)
    assert failed.error == jobs.STALLED_ERROR and failed.finished_at is not None
    # the job that was queued in the broken pool is submitted to the new one and runs
    wait_for(_status_is(factory, waiting, "succeeded"), 60, "the queued job ran after the kill")
    assert _job(factory, waiting).result["pid"] != pid
    later = _submit(factory, runner, tmp_path, released=True)
    wait_for(_status_is(factory, later, "succeeded"), 60, "a job submitted afterwards ran")
    assert runner.restarts == 1
    assert jobs.worker_alive(failed.worker) is False


def test_start_up_sweep_fails_stalled_rows_and_runs_queued_ones(
    db_url: str, factory: sessionmaker[Session], tmp_path: Path
) -> None:
    dead, elsewhere = _dead_identity(), "another-host:4242:99"
    with factory.begin() as db:
        ids = {name: db.scalar(insert(Job).values(
            kind=helpers.KIND, params={"dir": str(tmp_path)}, status=status, worker=worker,
            message=status).returning(Job.id))
            for name, status, worker in [("dead", "running", dead), ("legacy", "running", None),
                                         ("elsewhere", "running", elsewhere),
                                         ("alive", "running", jobs.worker_identity()),
                                         ("stranded", "queued", None)]}
    (tmp_path / f"release-{ids['stranded']}").touch()

    runner = jobs.LocalJobRunner(db_url)
    try:
        assert runner.wait_ready()
        # the start-up sweep fails stalled rows before it submits the queued ones
        wait_for(_status_is(factory, ids["stranded"], "succeeded"), 60, "the stranded job ran")
        for name in ("dead", "legacy"):
            row = _job(factory, ids[name])
            assert (row.status, row.error) == ("failed", jobs.STALLED_ERROR), name
        for name in ("elsewhere", "alive"):  # another host's, or a live process's: left alone
            assert _job(factory, ids[name]).status == "running", name
    finally:
        runner.close()


def test_close_ends_the_worker_and_fails_its_job(
    db_url: str, factory: sessionmaker[Session], tmp_path: Path
) -> None:
    runner = jobs.LocalJobRunner(db_url)
    job_id = _submit(factory, runner, tmp_path)
    pid = _started_pid(tmp_path, job_id)
    identity = jobs.worker_identity(pid)
    queued = _submit(factory, runner, tmp_path)

    runner.close()

    assert jobs.worker_alive(identity) is False
    row = _job(factory, job_id)
    assert (row.status, row.error) == ("failed", jobs.SHUTDOWN_ERROR)
    assert _job(factory, queued).status == "queued"  # runs after the next start


_PARENT = """
import sys, time
from gaitloop.db.engine import make_engine, make_session_factory
from gaitloop.runtime import jobs
from tests.api import job_worker_helpers as helpers

url, where = sys.argv[1], sys.argv[2]
helpers.register()
runner = jobs.LocalJobRunner(url)
factory = make_session_factory(make_engine(url))
with factory.begin() as db:
    jobs.create_job(db, runner, helpers.KIND, {"dir": where})
time.sleep(300)
"""


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["kill-9", "term"])
def test_the_worker_dies_with_its_app(
    db_url: str, factory: sessionmaker[Session], tmp_path: Path, sig: signal.Signals
) -> None:
    """Not even the app's shutdown runs here (SIGKILL, or SIGTERM with no handler): the kernel
    (PR_SET_PDEATHSIG) or the worker's parent watch ends the worker."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get(
        "PYTHONPATH", "")])}
    parent = subprocess.Popen([sys.executable, "-c", _PARENT, db_url, str(tmp_path)],
                              cwd=REPO, env=env)
    try:
        pid = _started_pid(tmp_path, 1)
        stat = Path(f"/proc/{pid}/stat").read_text()
        assert int(stat[stat.rindex(")") + 2:].split()[1]) == parent.pid  # the app's child
        identity = jobs.worker_identity(pid)
        parent.send_signal(sig)
        parent.wait(30)
        wait_for(lambda: jobs.worker_alive(identity) is False, 15, "the orphaned worker exited")
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
    # the next start fails the job it left running
    assert _job(factory, 1).status == "running"
    swept = jobs.sweep_stalled(factory, None)
    assert swept.failed == [1] and _job(factory, 1).error == jobs.STALLED_ERROR


# --- the sweep, on every backend ---------------------------------------------------------------

def _row(db: Session, status: str, worker: str | None, kind: str = helpers.KIND,
         params: dict | None = None) -> int:
    job = Job(kind=kind, params=params or {}, status=status, worker=worker, message=status)
    db.add(job)
    db.flush()
    return job.id


def test_sweep_fails_dead_workers_jobs_and_resubmits_unheld_queued_ones(
    db_session_factory: sessionmaker[Session],
) -> None:
    with db_session_factory.begin() as db:
        dead = _row(db, "running", _dead_identity())
        alive = _row(db, "running", jobs.worker_identity())
        reused = _row(db, "running", jobs.worker_identity().rsplit(":", 1)[0] + ":1")  # pid reused
        held, stranded = _row(db, "queued", None), _row(db, "queued", None)
        done = _row(db, "succeeded", None)
    submitted: list[int] = []
    swept = jobs.sweep_stalled(db_session_factory, submitted.append, held={held})
    assert swept.failed == [dead, reused] and submitted == swept.resubmitted == [stranded]
    with db_session_factory() as db:
        status = dict(db.execute(select(Job.id, Job.status)).all())
    assert (status[dead], status[alive], status[reused], status[done]) == (
        "failed", "running", "failed", "succeeded")
    # fresh queued jobs are their creator's to submit (the periodic sweep's grace)
    assert jobs.sweep_stalled(db_session_factory, submitted.append, queued_grace_s=60).resubmitted \
        == []


def test_an_export_whose_worker_died_mid_store_keeps_no_file(
    db_session_factory: sessionmaker[Session],
) -> None:
    class Ignore:
        def submit(self, job_id: int) -> None: ...
        def close(self) -> None: ...

    with db_session_factory.begin() as db:
        job = export_jobs.create_export(db, Ignore(), None, "zip", False,
                                        parse_filter(None, None, None, ()))
        export_id = job.params["export_id"]
        job.status, job.worker = "running", _dead_identity()
        db.flush()
        db.execute(insert(StudyExportChunk), [
            {"export_id": export_id, "seq": i, "data": b"x" * 10} for i in range(2)])
        row = db.get(StudyExport, export_id)
        row.sha256, row.size_bytes, row.n_chunks = "0" * 64, 20, 2  # killed just after storing
        job_id = job.id
    assert jobs.sweep_stalled(db_session_factory, None).failed == [job_id]
    with db_session_factory() as db:
        row, job = db.get(StudyExport, export_id), db.get(Job, job_id)
        assert export_jobs.export_status(row, job) == "failed"
        assert row.sha256 is None and row.ready_at is None
        assert db.scalar(select(func.count()).select_from(StudyExportChunk).where(
            StudyExportChunk.export_id == export_id)) == 0


# --- PostgreSQL: procrastinate's stalled jobs ----------------------------------------------------

@pytest.fixture
def pg_queue_url(postgres_only_url: str) -> Iterator[str]:
    """The migrated PostgreSQL test database (the job queue's tables included), for a test that
    commits for real (procrastinate uses connections of its own, outside the rolled-back test
    transaction); it removes what it wrote. Not parametrised over SQLite: it exists only on
    PostgreSQL (``.ci/run`` sets GAITLOOP_TEST_DATABASE_URL, so there it always runs)."""
    from gaitloop.db import migrate

    migrate.upgrade(postgres_only_url)
    yield postgres_only_url


def _remove_jobs(factory: sessionmaker[Session], ids: list[int]) -> None:
    from sqlalchemy import delete, text

    from gaitloop.db.models import Event
    from gaitloop.runtime import events

    with factory.begin() as db:
        db.execute(text("DELETE FROM procrastinate_jobs WHERE task_name = :t"
                        " AND (args->>'job_id')::int = ANY(:ids)"),
                   {"t": "gaitloop:gaitloop.run_job", "ids": ids})
        db.execute(delete(Event).where(Event.stream.in_([events.job_stream(i) for i in ids])))
        db.execute(delete(Job).where(Job.id.in_(ids)))


def test_procrastinate_stalled_jobs_are_failed_retried_or_deferred_again(pg_queue_url: str) -> None:
    import asyncio
    from datetime import timedelta

    from gaitloop.db.base import utcnow
    from gaitloop.runtime import job_queue

    engine = make_engine(pg_queue_url)
    factory = make_session_factory(engine)
    long_ago = utcnow() - timedelta(seconds=job_queue.ORPHAN_GRACE_S + 60)
    with factory.begin() as db:
        running = _row(db, "running", "another-host:4242:99")  # its worker stalled
        fetched = _row(db, "queued", None)  # its worker stalled before starting it
        orphan = _row(db, "queued", None)  # its defer was lost
        fresh = _row(db, "queued", None)  # still queued in procrastinate: left alone
        db.get(Job, orphan).created_at = db.get(Job, fresh).created_at = long_ago
    ids = [running, fetched, orphan, fresh]
    app = job_queue.make_app(pg_queue_url)
    task = app.configure_task(job_queue.RUN_TASK, queue=job_queue.QUEUE)

    async def scenario() -> tuple[job_queue.Recovered, dict[int, list[str]]]:
        async with app.open_async():
            q = {i: await task.defer_async(job_id=i) for i in (running, fetched, fresh)}
            # a worker took two jobs and was pruned (no heartbeat): doing, without a worker
            await app.connector.execute_query_async(
                "UPDATE procrastinate_jobs SET status = 'doing' WHERE id = ANY(%(ids)s)",
                ids=[q[running], q[fetched]])
            done = await job_queue.recover_stalled(app, pg_queue_url)
            states: dict[int, list[str]] = {}
            for j in await app.job_manager.list_jobs_async(task=job_queue.RUN_TASK):
                if j.task_kwargs.get("job_id") in ids:  # the database may hold other tests' jobs
                    states.setdefault(int(j.task_kwargs["job_id"]), []).append(j.status)
            return done, states

    try:
        done, states = asyncio.run(scenario())
        mine = [[i for i in found if i in ids] for found in (done.failed, done.retried,
                                                              done.deferred)]
        assert mine == [[running], [fetched], [orphan]]
        assert states == {running: ["failed"], fetched: ["todo"], fresh: ["todo"],
                          orphan: ["todo"]}
        row = _job(factory, running)
        assert (row.status, row.error) == ("failed", jobs.STALLED_ERROR)
        assert {_job(factory, i).status for i in (fetched, orphan, fresh)} == {"queued"}
    finally:
        _remove_jobs(factory, ids)
        engine.dispose()
