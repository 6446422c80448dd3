"""Server-Sent Events for one event stream, with replay by ``Last-Event-ID``.

Protocol: persisted events carry ``id:`` (the ``events`` row id); ephemeral ones (``measurement``)
carry none, so the browser's ``lastEventId`` always names the last persisted event it saw. A client
that connects without ``Last-Event-ID`` first receives one ``state`` event (the resource's current
state, built by the route), then everything newer. A client that reconnects with it receives every
persisted event after that id, once, in order.

Where events come from: the table only on connect (the ``state`` snapshot or the replay after
``Last-Event-ID``); after that the bus hands each committed event to the stream whole
(:class:`~gaitloop.services.events.Persisted`, JSON encoded once for all clients), so a live
client costs no query per event. The table is read again on a bare ``Wake`` (an event too large
for a NOTIFY, a reconnected listener), when the client's queue overflowed, every
``bus.fallback_poll_s`` (2 s in-process: events written by a process with no bus to this one;
15 s on PostgreSQL, whose NOTIFYs reach every listener), and when an event's ``prev`` (the stream's event
before it) is newer than the last one sent — the client lacks one that only the table has. So
events go out in id order, each once: the stream keeps the id of the last one sent. A re-read
that is due interrupts the draining of the queue, so a queue kept full by plot samples cannot
hold back a persisted event that only the table has.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any

from fastapi import Request
from sqlalchemy.orm import Session, sessionmaker
from sse_starlette import EventSourceResponse, ServerSentEvent
from starlette.concurrency import run_in_threadpool

from gaitloop.db.engine import read_only
from gaitloop.services import events as ev

__all__ = ["event_stream_response", "parse_last_event_id", "stream_events", "table_rows"]


def parse_last_event_id(request: Request) -> int | None:
    raw = request.headers.get("last-event-id") or request.query_params.get("last_event_id")
    if raw is None or raw == "":
        return None
    try:
        value = int(raw)
    except ValueError:
        return None
    return value if value >= 0 else None


def event_stream_response(
    request: Request,
    stream: str,
    state: Callable[[Session], dict[str, Any]],
    request_session: Session | None = None,
) -> EventSourceResponse:
    """An SSE response for ``stream``; ``state(session)`` builds the initial ``state`` payload.

    ``request_session`` (the route's own session, used for auth and existence checks) is
    committed and closed here: a stream lasts minutes, and an open transaction would hold
    SQLite's lock (and a pooled connection) for all of it. The stream uses short sessions.
    """
    if request_session is not None:
        request_session.commit()
        request_session.close()
    factory: sessionmaker[Session] = request.app.state.session_factory
    last_seen = parse_last_event_id(request)

    def snapshot() -> tuple[int, dict[str, Any]]:
        with read_only(factory) as session:
            return ev.last_event_id(session, stream), state(session)

    async def generate() -> AsyncIterator[ServerSentEvent]:
        bus = ev.get_bus()
        sub = bus.subscribe([stream])  # before reading, so nothing falls between read and wait
        try:
            async for item in stream_events(
                sub, last_seen=last_seen,
                snapshot=lambda: run_in_threadpool(snapshot),
                fetch=lambda after: run_in_threadpool(table_rows, factory, stream, after),
                poll_s=bus.fallback_poll_s, disconnected=request.is_disconnected,
            ):
                yield item
        finally:
            bus.unsubscribe(sub)

    return EventSourceResponse(generate(), ping=15, headers={"Cache-Control": "no-store"})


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
