"""Server-Sent Events for one event stream, with replay by ``Last-Event-ID``.

Protocol: persisted events carry ``id:`` (the ``events`` row id); ephemeral ones (``measurement``)
carry none, so the browser's ``lastEventId`` always names the last persisted event it saw. A client
that connects without ``Last-Event-ID`` first receives one ``state`` event (the resource's current
state, built by the route), then everything newer. A client that reconnects with it receives every
persisted event after that id, once, in order.

Where events come from: the table only on connect (the ``state`` snapshot or the replay after
``Last-Event-ID``); after that the bus hands each committed event to the stream whole
(:class:`~gaitloop.runtime.events.Persisted`, JSON encoded once for all clients), so a live
client costs no query per event. The table is read again on a bare ``Wake`` (an event too large
for a NOTIFY, a reconnected listener), when the client's queue overflowed, every
``bus.fallback_poll_s`` (2 s in-process: events written by a process with no bus to this one;
15 s on PostgreSQL, whose NOTIFYs reach every listener), and when an event's ``prev`` (the stream's event
before it) is newer than the last one sent — the client lacks one that only the table has. So
events go out in id order, each once: the stream keeps the id of the last one sent. A re-read
that is due interrupts the draining of the queue, so a queue kept full by plot samples cannot
hold back a persisted event that only the table has.

Reconnect storms (a restart makes every open browser reconnect at once): a stream's connect
phase — the caller's lookup, the route's existence check, the first table read (snapshot or
replay) — needs a pooled connection and worker threads, and before it ended the lookup held its
connection across a thread hop. 250 connects at once left every thread waiting for a connection
held by a request waiting for a thread: 500s after the pool's 30-s timeout, and the rest of the
API stalled. So connects pass a bounded admission (:class:`StreamAdmission`, the route's first
dependency, before any query): a few at a time, a short wait for a turn, and beyond it 503 with
a jittered ``Retry-After`` at once; and every table read of a stream (connect, re-read, poll)
takes one of a few turns of its own. Once connected, a stream holds no pooled connection while
it waits.
"""

from __future__ import annotations

import asyncio
import functools
import random
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any, TypeVar

import anyio
import anyio.to_thread
from fastapi import Request
from sqlalchemy.orm import Session, sessionmaker
from sse_starlette import EventSourceResponse, ServerSentEvent
from starlette.exceptions import HTTPException
from starlette.types import Receive, Scope, Send

from gaitloop.db.engine import read_only
from gaitloop.runtime import events as ev

__all__ = [
    "StreamAdmission",
    "StreamTicket",
    "admit_stream",
    "event_stream_response",
    "parse_last_event_id",
    "stream_events",
    "stream_responses",
    "table_rows",
]

T = TypeVar("T")

#: a stream's connect phase may wait this long for a turn before it is refused with 503
ADMISSION_WAIT_S = 2.0
#: how many may wait for a turn at once, per connect turn; more are refused at once
WAITERS_PER_TURN = 16
#: the Retry-After of a refused connect, in whole seconds (random in this range: jitter)
RETRY_AFTER_S = (2, 8)
#: a turn is given back at the latest after this long (a response that never ran, say)
TICKET_HOLD_S = 60.0
#: the ``retry:`` (ms) a stream tells EventSource clients, randomised so that a restart's
#: reconnects are spread out
RECONNECT_MS = (1000, 6000)


class StreamTicket:
    """A stream's turn in the connect phase; :meth:`release` (idempotent) gives it back."""

    def __init__(self, admission: StreamAdmission) -> None:
        self._admission: StreamAdmission | None = admission
        self.handed_over = False
        self._timer = asyncio.get_running_loop().call_later(TICKET_HOLD_S, self.release)

    def release(self) -> None:
        if self._admission is not None:
            admission, self._admission = self._admission, None
            self._timer.cancel()
            admission.connect.release()


class StreamAdmission:
    """The bounded admission of one app's streams.

    ``connect`` turns: streams in their connect phase at once (lookup, existence check, first
    table read); at most ``waiters`` more wait, each at most ``wait_s``, for a turn. ``reads``:
    table reads of connected streams (re-reads, polls) in worker threads at once. Both together
    stay well below the connection pool, so streams cannot take every connection, and each
    admitted request holds at most one connection at a time.
    """

    def __init__(self, connect_turns: int, read_turns: int, *, wait_s: float = ADMISSION_WAIT_S,
                 waiters: int | None = None) -> None:
        self.connect = asyncio.Semaphore(connect_turns)
        self.reads = anyio.CapacityLimiter(read_turns)
        self.connect_turns, self.read_turns = connect_turns, read_turns
        self.wait_s = wait_s
        self.max_waiters = connect_turns * WAITERS_PER_TURN if waiters is None else waiters
        self.waiting = 0
        self.refused = 0
        self.loop = asyncio.get_running_loop()

    @classmethod
    def for_pool(cls, capacity: int) -> StreamAdmission:
        """Turns sized to a pool of ``capacity`` connections (PostgreSQL 30, SQLite 70)."""
        turns = max(2, min(16, capacity // 4))
        return cls(turns, turns)

    async def enter(self) -> StreamTicket:
        """A turn, or :class:`~starlette.exceptions.HTTPException` 503 with ``Retry-After``."""
        if self.waiting >= self.max_waiters or (self.connect.locked() and self.wait_s <= 0):
            raise self._refusal()
        self.waiting += 1
        try:
            await asyncio.wait_for(self.connect.acquire(), self.wait_s)
        except TimeoutError:
            raise self._refusal() from None
        finally:
            self.waiting -= 1
        return StreamTicket(self)

    def _refusal(self) -> HTTPException:
        self.refused += 1
        wait = random.randint(*RETRY_AFTER_S)
        return HTTPException(503, f"too many live streams are connecting; retry in {wait} s",
                             headers={"Retry-After": str(wait), "Cache-Control": "no-store"})

    async def read(self, func: Callable[..., T], *args: Any) -> T:
        """``func(*args)`` in a worker thread, in one of the ``reads`` turns."""
        return await anyio.to_thread.run_sync(functools.partial(func, *args), limiter=self.reads)


def stream_admission(request: Request) -> StreamAdmission:
    """The app's admission, made on first use (on the event loop) and sized to its engine's
    pool; an app served again on another loop (tests) gets a new one."""
    admission = getattr(request.app.state, "stream_admission", None)
    loop = asyncio.get_running_loop()
    if admission is None or admission.loop is not loop:
        pool = request.app.state.engine.pool
        size = pool.size() if callable(getattr(pool, "size", None)) else 5
        capacity = size + max(0, getattr(pool, "_max_overflow", 0))
        admission = StreamAdmission.for_pool(capacity)
        request.app.state.stream_admission = admission
    return admission


async def admit_stream(request: Request) -> AsyncIterator[StreamTicket]:
    """A stream route's first dependency (declare it before the principal, with
    ``scope="function"``): a connect turn, or 503 with ``Retry-After`` before any query.

    The turn lasts until the stream's first table read (snapshot or replay) is done, or the
    route fails.
    """
    ticket = await stream_admission(request).enter()
    try:
        yield ticket
    finally:
        if not ticket.handed_over:
            ticket.release()


class _StreamResponse(EventSourceResponse):
    """Gives the connect turn back when the response ends, whatever happened to it."""

    ticket: StreamTicket | None = None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        try:
            await super().__call__(scope, receive, send)
        finally:
            if self.ticket is not None:
                self.ticket.release()


def parse_last_event_id(request: Request) -> int | None:
    raw = request.headers.get("last-event-id") or request.query_params.get("last_event_id")
    if raw is None or raw == "":
        return None
    try:
        value = int(raw)
    except ValueError:
        return None
    return value if value >= 0 else None


def stream_responses(kinds: str) -> dict[int | str, dict[str, Any]]:
    """The ``responses=`` of a route answering with :func:`event_stream_response` (declare
    ``response_class=EventSourceResponse`` with it): the ``text/event-stream`` media type and
    the event kinds ``kinds`` (words) it sends after the ``state`` snapshot."""
    return {200: {"description": f"Server-Sent Events: `state` on connect, then {kinds}; "
                                 "reconnect with Last-Event-ID to replay what was missed",
                  "content": {"text/event-stream": {"schema": {"type": "string"}}}},
            503: {"description": "too many streams connecting at once; retry after "
                                 "Retry-After seconds"}}


def event_stream_response(
    request: Request,
    stream: str,
    state: Callable[[Session], dict[str, Any]],
    request_session: Session | None = None,
    ticket: StreamTicket | None = None,
    kinds: frozenset[str] | None = None,
) -> EventSourceResponse:
    """An SSE response for ``stream``; ``state(session)`` builds the initial ``state`` payload.

    ``request_session`` (the route's own session, used for auth and existence checks) is
    committed and closed here: a stream lasts minutes, and an open transaction would hold
    SQLite's lock (and a pooled connection) for all of it. The stream uses short sessions, one
    per table read, each in one of the admission's read turns. ``ticket`` (from
    :func:`admit_stream`) is held until the first table read is done. ``kinds``: send only
    events of these kinds (and the ``state`` snapshot); None sends every kind.
    """
    if request_session is not None:
        request_session.commit()
        request_session.close()
    factory: sessionmaker[Session] = request.app.state.session_factory
    last_seen = parse_last_event_id(request)
    if ticket is not None:
        ticket.handed_over = True

    def snapshot() -> tuple[int, dict[str, Any]]:
        with read_only(factory) as session:
            return ev.last_event_id(session, stream), state(session)

    async def first_snapshot() -> tuple[int, dict[str, Any]]:
        return await stream_admission(request).read(snapshot)

    async def fetch(after: int) -> list[tuple[int, str, str]]:
        try:
            return await stream_admission(request).read(table_rows, factory, stream, after)
        finally:
            if ticket is not None:
                ticket.release()  # connected: the first read (the replay) is done

    async def generate() -> AsyncIterator[ServerSentEvent]:
        bus = ev.get_bus()
        sub = bus.subscribe([stream])  # before reading, so nothing falls between read and wait
        try:
            # a jittered reconnection delay: after a restart, browsers come back spread out
            yield ServerSentEvent(retry=random.randint(*RECONNECT_MS))
            async for item in stream_events(
                sub, last_seen=last_seen, snapshot=first_snapshot, fetch=fetch,
                poll_s=bus.fallback_poll_s, disconnected=request.is_disconnected,
            ):
                if kinds is None or item.event in kinds or item.event == "state" \
                        or item.event is None:
                    yield item
        finally:
            bus.unsubscribe(sub)
            if ticket is not None:
                ticket.release()

    response = _StreamResponse(generate(), ping=15, headers={"Cache-Control": "no-store"})
    response.ticket = ticket
    return response


def table_rows(factory: sessionmaker[Session], stream: str, after: int) -> list[tuple[int, str, str]]:
    """One page of ``stream``'s persisted events after id ``after``: (id, kind, JSON data)."""
    with read_only(factory) as session:
        return [(e.id, e.kind, ev.encode_payload(e.payload))
                for e in ev.events_after(session, stream, after)]


async def stream_events(
    sub: ev.Subscription,
    *,
    last_seen: int | None,
    snapshot: Callable[[], Awaitable[tuple[int, dict[str, Any]]]],
    fetch: Callable[[int], Awaitable[list[tuple[int, str, str]]]],
    poll_s: float,
    disconnected: Callable[[], Awaitable[bool]],
) -> AsyncIterator[ServerSentEvent]:
    """The events of one SSE connection, from ``sub`` (already subscribed) and the table.

    ``snapshot()`` gives (last event id of the stream, state payload); ``fetch(after)`` the
    persisted rows ``(id, kind, data)`` after an id, one page; ``poll_s`` the fallback re-read
    interval in seconds; ``disconnected()`` whether the client has gone.

    The queue is drained item by item, but never past a reason to re-read the table (a dropped
    persisted event, a gap before the next one, the poll interval): a device that keeps the queue
    full of plot samples must not hold back a persisted event that only the table still has.
    """
    if last_seen is None:
        after, payload = await snapshot()
        yield ServerSentEvent(data=ev.encode_payload(payload), event="state", id=str(after))
    else:
        after = last_seen
    last = after  # id of the last persisted event sent (or known to the client)
    loop = asyncio.get_running_loop()
    reread, read_at = True, 0.0  # first, replay what the client missed

    def table_due() -> bool:
        return reread or sub.lagged or loop.time() - read_at >= poll_s

    while True:
        if table_due():
            reread, sub.lagged, read_at = False, False, loop.time()
            while True:  # in pages: a long absence may have missed many
                rows = await fetch(last)
                for eid, kind, data in rows:
                    last = eid
                    yield ServerSentEvent(data=data, event=kind, id=str(eid))
                if len(rows) < ev.REPLAY_PAGE:
                    break
        item = await sub.get(max(0.0, read_at + poll_s - loop.time()))
        if item is None:
            if await disconnected():
                return
            continue
        while item is not None:
            if isinstance(item, ev.Ephemeral):
                yield ServerSentEvent(data=item.encoded(), event=item.kind)
            elif isinstance(item, ev.Persisted):
                if item.id > last and item.prev <= last:  # the next one: send it
                    last = item.id
                    yield ServerSentEvent(data=item.data, event=item.kind, id=str(item.id))
                elif item.id > last:  # one before it is only in the table
                    reread = True
            else:  # a bare wake-up: the event is only in the table
                reread = True
            if table_due():
                break
            item = None if sub.queue.empty() else sub.queue.get_nowait()
