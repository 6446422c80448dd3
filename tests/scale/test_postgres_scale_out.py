"""Scale-out on PostgreSQL: two app processes, separate job workers, events across processes.

* Two ``gaitloop serve`` processes (A, B) on one database stand for app workers on several
  machines; ``--workers 2`` is checked separately. Jobs go to procrastinate and are run by two
  ``gaitloop worker`` processes.
* An event published in one process (the job worker, or app B's virtual device) reaches an SSE
  client of another (app A) — through LISTEN/NOTIFY.
* Jobs submitted concurrently through both apps are each run exactly once.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import sqlalchemy as sa
from sqlalchemy import text

from tests.conftest import DEMO_SUBJECTS, LiveServer, signed_in
from tests.sse_client import FROM_START, collect_until

API = "/api/v1"


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    tmp = tmp_path_factory.mktemp("scale")
    env = {"GAITLOOP_JOB_QUEUE": "procrastinate"}
    # A on a clone of the run's seeded demo database (PostgreSQL), B on the same database
    a = LiveServer(tmp / "a", extra_env=env, seed_subjects=DEMO_SUBJECTS, backend="postgresql")
    url = a.database_url
    b = LiveServer(tmp / "b", extra_env=env, database_url=url, prepare=False)
    worker_env = {**a.env}
    logs = [open(tmp / f"worker{i}.log", "w+") for i in range(2)]  # noqa: SIM115
    workers = [
        subprocess.Popen([sys.executable, "-m", "gaitloop", "worker", "--name", f"w{i}"],
                         env=worker_env, stdout=logs[i], stderr=subprocess.STDOUT)
        for i in range(2)
    ]
    try:
        yield {"url": url, "a": a, "b": b, "workers": workers, "logs": logs}
    finally:
        for w in workers:
            w.terminate()
        for w in workers:
            try:
                w.wait(timeout=15)
            except subprocess.TimeoutExpired:
                w.kill()
        for f in logs:
            f.close()
        a.stop()
        b.stop()


_login = signed_in


def test_job_progress_from_a_worker_reaches_a_client_of_another_app(cluster) -> None:
    on_b = _login(cluster["b"], "researcher")
    on_a = _login(cluster["a"], "researcher")
    job = on_b.post(f"{API}/models", json={"levels": 2})
    assert job.status_code == 202, job.text
    jid = job.json()["id"]
    evs = collect_until(on_a, f"{API}/jobs/{jid}/events", {"model_ready"}, timeout_s=120,
                        last_event_id=FROM_START)
    progress = [e.data["progress"] for e in evs if e.event == "job_progress"]
    assert progress == sorted(progress)  # never backwards
    assert evs[-1].event == "model_ready"
    deadline = time.monotonic() + 30
    while on_a.get(f"{API}/jobs/{jid}").json()["status"] != "succeeded":
        assert time.monotonic() < deadline, on_a.get(f"{API}/jobs/{jid}").json()
        time.sleep(0.2)
    assert on_a.get(f"{API}/jobs/{jid}").json()["progress"] == 1.0


def test_concurrent_jobs_run_exactly_once(cluster) -> None:
    clients = [_login(cluster["a"], "researcher"), _login(cluster["b"], "researcher")]
    engine = sa.create_engine(cluster["url"].replace("postgresql+psycopg", "postgresql+psycopg"))
    with engine.connect() as conn:
        before = conn.execute(text("SELECT count(*) FROM models")).scalar()
    ids = [clients[i % 2].post(f"{API}/models", json={"levels": 2}).json()["id"]
           for i in range(4)]
    deadline = time.monotonic() + 180
    while True:
        states = [clients[0].get(f"{API}/jobs/{j}").json()["status"] for j in ids]
        if all(s in ("succeeded", "failed") for s in states):
            break
        assert time.monotonic() < deadline, states
        time.sleep(0.5)
    errors = [clients[0].get(f"{API}/jobs/{j}").json().get("error") for j in ids]
    assert states == ["succeeded"] * 4, errors
    with engine.connect() as conn:
        after = conn.execute(text("SELECT count(*) FROM models")).scalar()
        started = conn.execute(text(
            "SELECT count(*) FROM events WHERE kind = 'job_progress' AND "
            "payload->>'message' = 'started' AND stream = ANY(:s)"),
            {"s": [f"job:{j}" for j in ids]}).scalar()
        queue = conn.execute(text(
            "SELECT status, count(*) FROM procrastinate_jobs WHERE (args->>'job_id')::int = "
            "ANY(:ids) GROUP BY status"), {"ids": ids}).all()
    engine.dispose()
    assert after - before == 4  # four jobs, four models: none ran twice
    assert started == 4
    assert dict(queue) == {"succeeded": 4}
    logs = []
    for f in cluster["logs"]:
        f.flush()
        f.seek(0)
        logs.append(f.read())
    assert all("taking jobs" in log for log in logs)


def test_trial_events_cross_app_processes(cluster) -> None:
    on_b = _login(cluster["b"], "clinician")
    on_a = _login(cluster["a"], "clinician")
    tid = on_b.post(f"{API}/trials", json={"subject_id": 1, "device": "virtual", "scenario": 2,
                                          "speedup": 200}).json()["id"]
    # the walk is measured on B (its device); its ratings arrive through A, and whichever comes
    # second asks the default strategy (it reads the ratings), in either process
    rated = on_a.post(f"{API}/trials/{tid}/steps/0/ratings",
                      json={"HS": 2, "MS": 3, "TO": 2, "MSW": 2})
    assert rated.status_code == 200, rated.text
    evs = collect_until(on_a, f"{API}/trials/{tid}/events", {"recommendation", "stop"},
                        timeout_s=60, last_event_id=FROM_START)
    assert evs[-1].data["recommendation"]["with_ratings"] is True
    assert evs[-1].data["step"] == 0
    # a response through A is seen by a client of B
    on_a.post(f"{API}/trials/{tid}/steps/0/response",
              json={"answer": "unsure", "client_id": "x1"})
    evs_b = collect_until(on_b, f"{API}/trials/{tid}/events", {"response_logged"},
                          timeout_s=30, last_event_id=evs[-1].id)
    assert evs_b[-1].data["answer"] == "unsure"
    on_b.post(f"{API}/trials/{tid}/finish")


def test_serve_with_two_workers(cluster, tmp_path: Path) -> None:
    server = LiveServer(tmp_path, database_url=cluster["url"], prepare=False,
                        args=["--workers", "2"],
                        extra_env={"GAITLOOP_JOB_QUEUE": "procrastinate"})
    try:
        for _ in range(6):
            assert httpx.get(server.url + f"{API}/health").json()["status"] == "ok"
    finally:
        server.stop()
