"""A burst of write requests larger than the worker-thread pool completes (SQLite, real server).

On SQLite a write request holds the database's one write lock from its first statement to its
commit. If that span needed a second worker thread (the caller's lookup in one, the route in
another, the response validation in a third), a burst of more write requests than threads could
fill every thread with requests waiting for the lock while the holder waits for a thread: no
progress until the writer queue times out (30 s) and the requests fail with 500. The server
here has 4 worker threads and gets 24 concurrent trial starts and 24 concurrent ratings.
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import DEMO_PASSWORD, DEMO_SUBJECTS, LiveServer
from tests.fresh_loop import run_async

API = "/api/v1"
SETTINGS = {"hip_rom": 41, "hip_offset": 3, "knee_rom": 56, "knee_offset": 3, "speed": 2.0,
            "orthosis_speed": 0.55, "bws": 25}
BURST = 24


@pytest.fixture(scope="module")
def small_pool_server(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    server = LiveServer(tmp_path_factory.mktemp("burst"), seed_subjects=DEMO_SUBJECTS,
                        extra_env={"GAITLOOP_THREAD_POOL": "4"})
    try:
        yield server
    finally:
        server.stop()


async def _client(server: LiveServer, username: str) -> httpx.AsyncClient:
    client = httpx.AsyncClient(base_url=server.url, timeout=60.0)
    res = await client.post(f"{API}/auth/login",
                            json={"username": username, "password": DEMO_PASSWORD})
    assert res.status_code == 200, res.text
    client.headers["X-CSRF-Token"] = res.json()["csrf_token"]
    return client


async def _burst(server: LiveServer, username: str, requests) -> tuple[list[httpx.Response], float]:  # type: ignore[no-untyped-def]
    client = await _client(server, username)
    try:
        t0 = time.monotonic()
        responses = await asyncio.gather(*(send(client) for send in requests))
        return list(responses), time.monotonic() - t0
    finally:
        await client.aclose()


def test_more_concurrent_writes_than_threads_all_succeed(small_pool_server: LiveServer,
                                                        tmp_path: Path) -> None:
    def start(client: httpx.AsyncClient):  # type: ignore[no-untyped-def]
        return client.post(f"{API}/trials", json={"subject_id": 1, "device": "external",
                                                  "initial_settings": SETTINGS})

    responses, took = run_async(lambda: _burst(small_pool_server, "clinician", [start] * BURST))
    assert [r.status_code for r in responses] == [201] * BURST, [r.text for r in responses
                                                                 if r.status_code != 201][:2]
    assert len({r.json()["id"] for r in responses}) == BURST
    assert took < 25.0, f"{BURST} trial starts took {took:.1f} s (writer queue times out at 30 s)"

    # ratings: one condition per trial (its step 0), four phases each, all at once
    with httpx.Client(base_url=small_pool_server.url, timeout=30) as c:
        c.post(f"{API}/auth/login", json={"username": "clinician", "password": DEMO_PASSWORD})
        conditions = [c.get(f"{API}/trials/{r.json()['id']}").json()["steps"][0]["condition_id"]
                      for r in responses]

    def rate(cond: int):  # type: ignore[no-untyped-def]
        return lambda client: client.post(
            f"{API}/conditions/{cond}/ratings",
            json={"ratings": {"HS": 2, "MS": 3, "TO": 2, "MSW": 1}})

    rated, took = run_async(lambda: _burst(small_pool_server, "therapist",
                                      [rate(c) for c in conditions]))
    assert [r.status_code for r in rated] == [200] * BURST, [r.text for r in rated
                                                            if r.status_code != 200][:2]
    assert took < 25.0, f"{BURST} ratings took {took:.1f} s"
    assert small_pool_server.proc.poll() is None
    assert "writer queue timeout" not in small_pool_server.output()
