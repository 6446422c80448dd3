"""A real server on SQLite: reads take no write lock, and live events reach a client once.

* GET requests and device sample chunks are served while another connection holds SQLite's
  write lock (their sessions are read transactions); the export, a GET that records an audit
  entry, still commits that entry.
* A connected SSE client gets events delivered from memory (published by the server) and events
  only in the table (written by another process without a bus to the server), each exactly
  once and in id order; reconnecting with Last-Event-ID replays the same ids.
"""

from __future__ import annotations

import socket
import sqlite3
import threading
import time
from pathlib import Path

import httpx
import pytest
import sqlalchemy as sa

from tests.conftest import LiveServer, signed_in
from tests.sse_client import iter_sse

API = "/api/v1"
SETTINGS = {"hip_rom": 41, "hip_offset": 3, "knee_rom": 56, "knee_offset": 3, "speed": 2.0,
            "orthosis_speed": 0.55, "bws": 25}


@pytest.fixture(scope="module")
def server(seeded_server: LiveServer) -> LiveServer:
    return seeded_server


def _db_file(server: LiveServer) -> str:
    return server.database_url.removeprefix("sqlite:///")


def _external_trial(server: LiveServer) -> tuple[httpx.Client, httpx.Client, int]:
    admin = signed_in(server, "admin")
    token = admin.post(f"{API}/service-tokens", json={"name": f"dev-{time.monotonic_ns()}"}
                       ).json()["token"]
    clin = signed_in(server, "clinician")
    res = clin.post(f"{API}/trials", json={"subject_id": 1, "device": "external",
                                          "initial_settings": SETTINGS})
    assert res.status_code == 201, res.text
    dev = httpx.Client(base_url=server.url, timeout=30,
                       headers={"Authorization": f"Bearer {token}"})
    return clin, dev, res.json()["id"]


def _chunk(n: int = 100) -> dict:
    from gaitloop.core.signals import REQUIRED_CHANNELS

    chans = {name: [0.1] * n for name in REQUIRED_CHANNELS}
    chans["gait_index"] = [float(i % 100) for i in range(n)]
    return {"sample_rate": 200, "channels": chans}


def test_reads_and_sample_chunks_do_not_wait_for_the_write_lock(server: LiveServer) -> None:
    clin, dev, tid = _external_trial(server)
    researcher = signed_in(server, "researcher")
    holder = sqlite3.connect(_db_file(server), timeout=1, isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")  # the write lock, held by someone else
    try:
        quick = httpx.Timeout(5.0)  # a request queueing for the lock would wait 30 s
        assert clin.get(f"{API}/auth/me", timeout=quick).status_code == 200
        state = clin.get(f"{API}/trials/{tid}", timeout=quick)
        assert state.status_code == 200 and state.json()["id"] == tid
        assert researcher.get(f"{API}/trials", timeout=quick).status_code == 200
        res = dev.post(f"{API}/devices/{tid}/samples", json=_chunk(), timeout=quick)
        assert res.status_code == 200 and res.json()["accepted"] == 100, res.text
        # a write still waits for the lock (and gets it once released): sent while the lock is
        # held, and the lock kept until the server has taken the whole request in; it cannot
        # answer 200 before the release (its commit needs the lock), so a 200 after it is a
        # write that waited rather than failed
        writer = _raw_post(server, clin, f"{API}/trials/{tid}/physiological")
        _until(lambda: _server_has_read(writer), "the server read the write request")
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert _status(writer) == 200
    clin.post(f"{API}/trials/{tid}/finish")


def _raw_post(server: LiveServer, client: httpx.Client, path: str) -> socket.socket:
    """POST ``path`` with ``client``'s cookies and CSRF header on a socket of its own (so that
    its connection can be told apart in /proc/net/tcp); the response is read by :func:`_status`."""
    cookies = "; ".join(f"{k}={v}" for k, v in client.cookies.items())
    sock = socket.create_connection(("127.0.0.1", server.port), timeout=40)
    sock.sendall((f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n"
                  f"Cookie: {cookies}\r\nX-CSRF-Token: {client.headers['X-CSRF-Token']}\r\n"
                  "Content-Length: 0\r\nConnection: close\r\n\r\n").encode())
    return sock


def _server_has_read(sock: socket.socket) -> bool:
    """Both ends of ``sock`` in /proc/net/tcp: nothing left unacknowledged on this side and
    nothing left unread on the server's: the server process has read the request."""
    def key(addr: tuple[str, int]) -> str:
        return f"{socket.inet_aton(addr[0])[::-1].hex().upper()}:{addr[1]:04X}"

    mine, theirs = key(sock.getsockname()), key(sock.getpeername())
    queues = {}
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        fields = line.split()
        tx, rx = (int(q, 16) for q in fields[4].split(":"))
        queues[(fields[1], fields[2])] = (tx, rx)
    sent, read = queues.get((mine, theirs)), queues.get((theirs, mine))
    return sent is not None and read is not None and sent[0] == 0 and read[1] == 0


def _status(sock: socket.socket) -> int:
    with sock:
        head = b""
        while b"\r\n" not in head:
            chunk = sock.recv(4096)
            assert chunk, f"connection closed before a status line: {head!r}"
            head += chunk
    return int(head.split(b" ", 2)[1])


def _until(check, what: str, timeout_s: float = 10.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not check():
        assert time.monotonic() < deadline, f"not within {timeout_s} s: {what}"
        time.sleep(0.01)


def test_export_still_commits_its_audit_entry(server: LiveServer) -> None:
    researcher = signed_in(server, "researcher")
    engine = sa.create_engine(server.database_url)
    count = "SELECT count(*) FROM audit WHERE action = 'study.export'"
    try:
        with engine.connect() as conn:
            before = conn.execute(sa.text(count)).scalar()
        res = researcher.get(f"{API}/study/export", params={"format": "json"})
        assert res.status_code == 200 and res.headers["content-type"] == "application/json"
        with engine.connect() as conn:
            after = conn.execute(sa.text(count)).scalar()
            actor = conn.execute(sa.text(
                "SELECT actor, after FROM audit WHERE action = 'study.export' ORDER BY id DESC"
            )).first()
        assert after == before + 1
        assert actor[0] == "researcher" and '"format": "json"' in actor[1].replace('":"', '": "')
        # a refused export (bad format) records nothing
        assert researcher.get(f"{API}/study/export", params={"format": "xml"}).status_code == 422
        with engine.connect() as conn:
            assert conn.execute(sa.text(count)).scalar() == after
    finally:
        engine.dispose()


def _read_until(client: httpx.Client, url: str, n_persisted: int, last_event_id: str | None,
                timeout_s: float = 20.0, connected: threading.Event | None = None) -> list:
    """Persisted events (and the state) until ``n_persisted`` or the timeout; ``connected`` is
    set once the first event (the state snapshot) has arrived."""
    headers = {"Accept": "text/event-stream"}
    if last_event_id is not None:
        headers["Last-Event-ID"] = last_event_id
    got = []
    deadline = time.monotonic() + timeout_s
    with client.stream("GET", url, headers=headers, timeout=timeout_s) as res:
        assert res.status_code == 200
        for ev in iter_sse(res):
            if ev.event in ("comment", "measurement"):
                pass
            else:
                got.append(ev)
                if connected is not None:
                    connected.set()
            if sum(e.event != "state" for e in got) >= n_persisted or time.monotonic() > deadline:
                break
    return got


def test_events_from_memory_and_from_the_table_arrive_once_in_order(server: LiveServer) -> None:
    clin, dev, tid = _external_trial(server)
    url = f"{API}/trials/{tid}/events"
    holder: dict[str, list] = {}
    connected = threading.Event()

    def listen() -> None:
        holder["events"] = _read_until(clin, url, 4, None, connected=connected)

    t = threading.Thread(target=listen)
    t.start()
    assert connected.wait(30)  # the state snapshot arrived: what follows is live
    # published by the server: delivered from memory
    assert dev.post(f"{API}/devices/{tid}/settings", json={"settings": SETTINGS}
                    ).status_code == 200
    # written by another process with no bus to the server: found by the table poll
    engine = sa.create_engine(server.database_url)
    with engine.begin() as conn:
        conn.execute(sa.text("INSERT INTO events (stream, kind, payload, created_at) VALUES "
                             "(:s, 'note', '{\"from\": \"elsewhere\"}', CURRENT_TIMESTAMP)"),
                     {"s": f"trial:{tid}"})
    engine.dispose()
    assert clin.post(f"{API}/trials/{tid}/physiological").status_code == 200
    assert clin.post(f"{API}/trials/{tid}/finish").status_code == 200
    t.join(30)
    got = holder["events"]
    assert got[0].event == "state"
    live = [(int(e.id), e.event) for e in got[1:]]
    kinds = [k for _, k in live]
    assert sorted(kinds) == sorted(["device_settings", "note", "physiological",
                                    "trial_finished"])
    ids = [i for i, _ in live]
    assert ids == sorted(set(ids))  # increasing, none twice
    note = next(e for e in got if e.event == "note")
    assert note.data == {"from": "elsewhere"}
    # the table holds exactly these after the state's marker
    replay = _read_until(clin, url, len(live), got[0].id)
    assert [(int(e.id), e.event) for e in replay] == live


def test_a_finished_trial_takes_no_more_ratings_or_answers(server: LiveServer) -> None:
    clin, dev, tid = _external_trial(server)
    ratings = {"HS": 2, "MS": 2, "TO": 3, "MSW": 2}
    assert clin.post(f"{API}/trials/{tid}/steps/0/ratings", json=ratings).status_code == 200
    fin = clin.post(f"{API}/trials/{tid}/finish")
    assert fin.status_code == 200, fin.text
    outcome = clin.get(f"{API}/trials/{tid}").json()

    late = clin.post(f"{API}/trials/{tid}/steps/0/ratings",
                     json={"HS": 1, "MS": 1, "TO": 1, "MSW": 1})
    assert late.status_code == 409, late.text
    assert late.json()["error"]["code"] == "trial_finished"
    answer = clin.post(f"{API}/trials/{tid}/steps/0/response",
                       json={"answer": "agree", "client_id": "late-answer"})
    assert answer.status_code == 409, answer.text
    assert answer.json()["error"]["code"] == "trial_finished"
    after = clin.get(f"{API}/trials/{tid}").json()
    assert after["steps"][0]["ratings_sum"] == outcome["steps"][0]["ratings_sum"] == 9
    assert after["steps"][0]["response"] is None
    dev.close()
    clin.close()
