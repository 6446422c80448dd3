"""A reconnect storm: 250 SSE streams connecting in the same second (real server, loopback).

A restart makes every open browser reconnect at once. Before, the streams' connect phase
(authentication and snapshot) queued for pooled connections across thread hops until the pool
timed out: 100 of 250 got 500 after 30 s and the rest of the API nearly stopped. Now a bounded
admission lets a few connect at a time and answers the others 503 with ``Retry-After`` at once.

Asserted, on SQLite (and PostgreSQL when ``GAITLOOP_TEST_DATABASE_URL`` is set):

* no answer is a 500; every refused stream is a 503 with a ``Retry-After`` of a few seconds;
* every admitted stream receives its ``state`` snapshot;
* a health check and a trial read made during the storm answer within a few seconds;
* the refused streams, retried after their ``Retry-After`` (as a browser does), all connect —
  half of them resuming with ``Last-Event-ID``, which replays instead of sending a snapshot.

The numbers (streams admitted at once, time until all are connected) are printed; run with
``-s`` to see them: ``.venv/bin/pytest tests/e2e/test_sse_storm.py -s``.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from gaitloop.accounts.dependencies import SESSION_COOKIE
from tests.conftest import DEMO_PASSWORD, DEMO_SUBJECTS, LiveServer, backends, signed_in
from tests.fresh_loop import run_async

API = "/api/v1"
STORM = 250
SETTINGS = {"hip_rom": 41, "hip_offset": 3, "knee_rom": 56, "knee_offset": 3, "speed": 2.0,
            "orthosis_speed": 0.55, "bws": 25}
CONNECT_TIMEOUT_S = 40.0  # one connect attempt (a 500 after the pool timeout took 30 s)
ALL_CONNECTED_WITHIN_S = 75.0  # the storm and every retry
RESPONSIVE_S = 5.0  # a normal request during the storm


@pytest.fixture(params=backends())
def storm_server(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[LiveServer]:
    """A server on a copy of the run's seeded demo database, of each backend."""
    server = LiveServer(tmp_path, seed_subjects=DEMO_SUBJECTS, backend=request.param)
    try:
        yield server
    finally:
        server.stop()


@dataclass
class Stream:
    """One browser tab's stream: every attempt's status, and what it got when admitted."""

    n: int
    statuses: list[int] = field(default_factory=list)
    retry_after: list[str | None] = field(default_factory=list)
    first_event: str | None = None
    last_event_id: str | None = None
    connected_at: float | None = None
    writer: asyncio.StreamWriter | None = None
    error: str | None = None


async def _open(server: LiveServer) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    return await asyncio.open_connection("127.0.0.1", server.port)


async def _attempt(conn: tuple[asyncio.StreamReader, asyncio.StreamWriter], path: str,
                   cookie: str, s: Stream, t0: float, last_event_id: str | None = None) -> None:
    """One connect on an open socket (raw HTTP/1.1, so that all of them can be sent at once)."""
    reader, writer = conn
    resume = f"Last-Event-ID: {last_event_id}\r\n" if last_event_id is not None else ""
    writer.write(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: text/event-stream\r\n"
                 f"Cookie: {cookie}\r\n{resume}\r\n".encode())
    status: int | None = None
    buf = b""
    try:
        async with asyncio.timeout(CONNECT_TIMEOUT_S):
            await writer.drain()
            head = (await reader.readuntil(b"\r\n\r\n")).decode("latin-1")
            status = int(head.split(" ", 2)[1])
            fields = [line.split(":", 1) for line in head.split("\r\n")[1:] if ":" in line]
            headers = {k.strip().lower(): v.strip() for k, v in fields}
            s.statuses.append(status)
            s.retry_after.append(headers.get("retry-after"))
            if status != 200:
                writer.close()
                return
            s.connected_at = time.monotonic() - t0
            s.writer = writer  # stays open until the end of the test, like a browser tab
            if last_event_id is not None:
                return  # resumed: a replay of what is newer, if anything (no snapshot)
            while not _first_event(buf):  # the first event, whole
                chunk = await reader.read(65536)
                if not chunk:
                    break
                buf += chunk
    except (OSError, ValueError, IndexError, asyncio.IncompleteReadError, TimeoutError) as exc:
        if status is None:
            s.statuses.append(0)
            s.retry_after.append(None)
        s.error = f"{type(exc).__name__}: {exc}"
        writer.close()
        return
    s.first_event, s.last_event_id = _first_event(buf) or (None, None)


def _first_event(buf: bytes) -> tuple[str, str | None] | None:
    """(kind, id) of the first whole event in the (chunked) body read so far, if any."""
    for block in buf.decode("utf-8", "replace").split("\r\n\r\n")[:-1]:
        fields = dict(line.split(":", 1) for line in block.split("\r\n") if ":" in line)
        if "event" in fields:
            eid = fields.get("id")
            return fields["event"].strip(), eid.strip() if eid else None
    return None


async def _storm(server: LiveServer, cookie: str, trial_id: int) -> dict:
    path = f"{API}/trials/{trial_id}/events"
    streams = [Stream(i) for i in range(STORM)]
    # every socket first, then every request at once: all of them arrive in the same moment
    conns = await asyncio.gather(*(_open(server) for _ in streams))
    async with httpx.AsyncClient(base_url=server.url, timeout=CONNECT_TIMEOUT_S) as probe:
        res = await probe.post(f"{API}/auth/login",
                               json={"username": "clinician", "password": DEMO_PASSWORD})
        assert res.status_code == 200, res.text
        t0 = time.monotonic()
        storm = [asyncio.create_task(_attempt(c, path, cookie, s, t0))
                 for c, s in zip(conns, streams, strict=True)]

        async def timed(url: str) -> tuple[int, float]:
            start = time.monotonic()
            try:
                status = (await probe.get(url)).status_code
            except httpx.TimeoutException:
                status = 0
            return status, time.monotonic() - start

        await asyncio.sleep(0.2)  # the storm is under way
        during = [await timed(f"{API}/health"), await timed(f"{API}/trials/{trial_id}")]
        await asyncio.gather(*storm)
    first_round = [s.statuses[0] for s in streams]
    admitted_first = sum(1 for st in first_round if st == 200)
    first_round_s = max((s.connected_at or 0.0) for s in streams)

    # the refused retry after their Retry-After, as LiveStream does; half resume by id
    known_id = next((s.last_event_id for s in streams if s.last_event_id), None)
    deadline = t0 + ALL_CONNECTED_WITHIN_S

    async def retry(s: Stream) -> None:  # each on its own Retry-After, as LiveStream does
        while s.writer is None and time.monotonic() < deadline:
            await asyncio.sleep(float(s.retry_after[-1] or 1))
            await _attempt(await _open(server), path, cookie, s, t0,
                           known_id if s.n % 2 else None)

    await asyncio.gather(*(retry(s) for s in streams if s.writer is None))
    all_connected = time.monotonic() - t0
    for s in streams:
        if s.writer is not None:
            s.writer.close()
    return {"streams": streams, "during": during, "admitted_first": admitted_first,
            "first_round_s": first_round_s, "all_connected_s": all_connected}


def test_a_storm_of_stream_connects_gets_no_500_and_all_connect(storm_server: LiveServer
                                                               ) -> None:
    c = signed_in(storm_server, "clinician")
    res = c.post(f"{API}/trials", json={"subject_id": 1, "device": "external",
                                        "initial_settings": SETTINGS})
    cookie = f"{SESSION_COOKIE}={c.cookies[SESSION_COOKIE]}"
    c.close()
    assert res.status_code == 201, res.text
    trial_id = res.json()["id"]

    started = time.monotonic()
    out = run_async(lambda: _storm(storm_server, cookie, trial_id))
    streams: list[Stream] = out["streams"]
    statuses = [st for s in streams for st in s.statuses]
    backend = "postgresql" if storm_server.database_url.startswith("postgresql") else "sqlite"
    print(f"\n[{backend}] storm of {STORM}: {out['admitted_first']} admitted in the first round, "
          f"{statuses.count(503)} answers 503, {statuses.count(500)} answers 500, "
          f"{sum(len(s.statuses) for s in streams)} attempts; first round answered within "
          f"{out['first_round_s']:.1f} s, all connected after "
          f"{out['all_connected_s']:.1f} s; during the storm health {out['during'][0][1]:.2f} s, "
          f"trial read {out['during'][1][1]:.2f} s")

    assert 500 not in statuses, f"{statuses.count(500)} answers 500"
    assert set(statuses) <= {200, 503}, sorted(set(statuses))
    for s in streams:
        for st, ra in zip(s.statuses, s.retry_after, strict=True):
            if st == 503:
                assert ra is not None and 1 <= int(ra) <= 10, f"503 with Retry-After {ra!r}"
    assert all(s.writer is not None for s in streams), \
        f"{sum(s.writer is None for s in streams)} never connected: " \
        f"{[s.error for s in streams if s.error][:3]}"
    snapshots = [s for s in streams if len(s.statuses) == 1 or s.n % 2 == 0]
    assert all(s.first_event == "state" for s in snapshots), \
        {s.first_event for s in snapshots}
    for status, took in out["during"]:
        assert status == 200 and took < RESPONSIVE_S, out["during"]
    assert time.monotonic() - started < 110
