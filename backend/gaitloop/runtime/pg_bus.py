"""Event signals across app workers through PostgreSQL LISTEN/NOTIFY.

Why LISTEN/NOTIFY (and not Redis): the events are already rows in PostgreSQL, a NOTIFY issued in
the publishing transaction is delivered at commit and dropped on rollback — the signal can never
run ahead of the data — and a deployment needs no second service.

Payloads (each under NOTIFY's 8000-byte limit):

* ``P<origin> <id> <prev> <kind> <stream>\\n<data>`` — a committed event, whole (issued by
  :func:`gaitloop.runtime.events.publish` inside the publishing transaction);
* ``W<stream>`` — new events on ``stream`` too large to carry: subscribers re-read the table;
* ``E<origin>\\n<stream> <kind> <data>\\n…`` — a batch of ephemeral events (live plot samples).

A process delivers its own events to its own subscribers directly (after commit, or at once for
ephemeral ones) and its listener skips notifications of its own ``origin``: a local client does
not wait for a round trip through the server. Ephemeral events for other processes are queued
and sent by one thread, many per NOTIFY, so request threads never wait on a database
connection for plot data.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
from collections.abc import Sequence
from typing import Any

import psycopg

from gaitloop.db.engine import conninfo
from gaitloop.runtime.events import (
    MAX_NOTIFY_BYTES,
    PG_CHANNEL,
    Ephemeral,
    Persisted,
    RegistryBus,
    Wake,
    encode_payload,
    origin,
)

log = logging.getLogger("gaitloop.events")

__all__ = ["PostgresBus", "pack_ephemeral"]

MAX_PAYLOAD = MAX_NOTIFY_BYTES
SEND_QUEUE = 10_000  # ephemeral events waiting for the sender (older ones are dropped beyond)


def pack_ephemeral(items: Sequence[tuple[str, str, str]], who: str) -> list[str]:
    """``(stream, kind, data)`` triples packed into as few NOTIFY payloads as fit the limit.

    A single event larger than the limit is dropped (logged): plot chunks are far smaller.
    """
    head = f"E{who}"
    out: list[str] = []
    cur, size = [head], len(head)
    for stream, kind, data in items:
        line = f"{stream} {kind} {data}"
        n = len(line.encode()) + 1
        if len(head) + n > MAX_PAYLOAD:
            log.warning("ephemeral %s event on %s too large for NOTIFY; dropped", kind, stream)
            continue
        if size + n > MAX_PAYLOAD:
            out.append("\n".join(cur))
            cur, size = [head], len(head)
        cur.append(line)
        size += n
    if len(cur) > 1:
        out.append("\n".join(cur))
    return out


class PostgresBus(RegistryBus):
    """One LISTEN connection per process feeds the process's subscribers; one sender thread
    batches the process's ephemeral events out to the others."""

    fallback_poll_s = 15.0  # NOTIFYs reach a connected listener; reconnects wake every stream

    def __init__(self, database_url: str) -> None:
        super().__init__()
        self._dsn = conninfo(database_url)
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._outbox: queue.Queue[tuple[str, str, str] | None] = queue.Queue(SEND_QUEUE)
        self._connected_once = False
        self._thread = threading.Thread(target=self._listen, name="gaitloop-pg-listen", daemon=True)
        self._sender = threading.Thread(target=self._send_loop, name="gaitloop-pg-send",
                                        daemon=True)
        self._thread.start()
        self._sender.start()
        if not self._ready.wait(10.0):
            log.warning("PostgreSQL event listener not ready after 10 s; retrying in background")

    # --- receiving --------------------------------------------------------------------------
    def _listen(self) -> None:
        while not self._stop.is_set():
            try:
                with psycopg.connect(self._dsn, autocommit=True) as conn:
                    conn.execute(f"LISTEN {PG_CHANNEL}")
                    if self._connected_once:  # notifications may have been lost meanwhile
                        self.registry.wake_all()
                    self._connected_once = True
                    self._ready.set()
                    while not self._stop.is_set():
                        for note in conn.notifies(timeout=0.5):
                            self._dispatch(note.payload)
            except psycopg.Error as exc:
                if self._stop.is_set():
                    return
                log.warning("event listener lost its connection (%s); reconnecting", exc)
                self._stop.wait(1.0)

    def _dispatch(self, payload: str) -> None:
        try:
            tag = payload[:1]
            if tag == "W":
                self.registry.dispatch(Wake(payload[1:]))
            elif tag == "P":
                header, _, data = payload[1:].partition("\n")
                who, eid, prev, kind, stream = header.split(" ", 4)
                if who != origin():
                    self.registry.dispatch(Persisted(stream, int(eid), int(prev), kind,
                                                     json.loads(data), data))
            elif tag == "E":
                who, *lines = payload[1:].split("\n")
                if who != origin():
                    for line in lines:
                        stream, kind, data = line.split(" ", 2)
                        self.registry.dispatch(Ephemeral(stream, kind, json.loads(data), data))
        except ValueError:
            log.warning("ignored a malformed event notification")

    # --- sending ----------------------------------------------------------------------------
    def send_ephemeral(self, stream: str, kind: str, payload: dict[str, Any]) -> None:
        data = encode_payload(payload)
        self.registry.dispatch(Ephemeral(stream, kind, payload, data))
        try:
            self._outbox.put_nowait((stream, kind, data))
        except queue.Full:  # the database is not keeping up: plot samples are expendable
            pass

    def _send_loop(self) -> None:
        conn: psycopg.Connection | None = None
        while True:
            first = self._outbox.get()
            if first is None:
                break
            batch = [first]
            while len(batch) < 500:
                try:
                    more = self._outbox.get_nowait()
                except queue.Empty:
                    break
                if more is None:
                    self._outbox.put(None)
                    break
                batch.append(more)
            payloads = pack_ephemeral(batch, origin())
            try:
                if conn is None or conn.closed:
                    conn = psycopg.connect(self._dsn, autocommit=True)
                with conn.pipeline():
                    for body in payloads:
                        conn.execute("SELECT pg_notify(%s, %s)", (PG_CHANNEL, body))
            except psycopg.Error as exc:
                log.warning("could not send ephemeral events (%s)", exc)
                conn = None
        if conn is not None:
            conn.close()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=3.0)
        try:
            self._outbox.put(None, timeout=1.0)
        except queue.Full:
            pass
        self._sender.join(timeout=3.0)
