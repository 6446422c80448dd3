"""One SSE connection's loop (``api.sse.stream_events``) under a flood of plot samples.

A virtual device at 200× real time, or a slow client, keeps the connection's queue full of
``measurement`` items. A persisted event that the full queue dropped (or that reached this process
with no signal at all) is then only in the table, and must still go out: the loop has to stop
draining the queue to re-read it. Both runs read a real ``events`` table.
"""

from __future__ import annotations

import asyncio

from sqlalchemy.orm import Session, sessionmaker

from gaitloop.runtime import events
from gaitloop.web.sse import stream_events, table_rows
from tests.fresh_loop import run_async

FLOOD_PER_TURN = 4  # plot samples offered per event-loop turn: more than one is drained


async def _drain_until(
    factory: sessionmaker[Session], stream: str, *, poll_s: float, commit_unsignalled: bool,
    queue_size: int = 8, max_items: int = 20000,
) -> tuple[list[str], int]:
    """Stream ``stream`` under a flood; write one ``recommendation`` once streaming has begun.

    Returns (kinds of the persisted events sent, plot samples sent before the last of them).
    """
    with factory() as db:
        start = events.last_event_id(db, stream)
    sub = events.Subscription([stream], maxsize=queue_size)
    flooding = True

    async def flood() -> None:
        while flooding:
            for _ in range(FLOOD_PER_TURN):
                sub.deliver(events.Ephemeral(stream, "measurement", {"g": [1.0]}))
            await asyncio.sleep(0)

    async def fetch(after: int) -> list[tuple[int, str, str]]:
        return table_rows(factory, stream, after)

    async def snapshot() -> tuple[int, dict]:
        raise AssertionError("a reconnecting client gets no state snapshot")

    async def connected() -> bool:
        return False

    flooder = asyncio.create_task(flood())
    persisted: list[str] = []
    plots = plots_before = 0
    written = False
    try:
        gen = stream_events(sub, last_seen=start, snapshot=snapshot, fetch=fetch,
                            poll_s=poll_s, disconnected=connected)
        async for item in gen:
            if item.event == "measurement":
                plots += 1
            else:
                persisted.append(item.event)
                plots_before = plots
                break
            if not written and plots >= 20:  # the initial replay is over; the queue is full
                with factory() as db:
                    if commit_unsignalled:  # a process with no bus to this one wrote it
                        db.add(events.Event(stream=stream, kind="recommendation",
                                            payload={"step": 0}))
                        db.commit()
                    else:  # delivered whole, but to a full queue: dropped and flagged
                        row = events.publish(db, stream, "recommendation", {"step": 0})
                        db.commit()
                        sub.deliver(events.Persisted(stream, row.id, start, row.kind,
                                                     row.payload,
                                                     events.encode_payload(row.payload)))
                written = True
            await asyncio.sleep(0)  # the flood refills the queue between items
            if plots > max_items:
                break
        await gen.aclose()
    finally:
        flooding = False
        await flooder
    return persisted, plots_before


def _flooded(factory: sessionmaker[Session], trial_id: int, **how: object) -> tuple[list[str], int]:
    """:func:`_drain_until` on trial ``trial_id``'s stream, on a loop of its own."""
    stream = events.trial_stream(trial_id)
    return run_async(lambda: _drain_until(factory, stream, **how))  # type: ignore[arg-type]


def test_a_persisted_event_dropped_by_a_full_queue_goes_out_from_the_table(
    db_session_factory: sessionmaker[Session],
) -> None:
    persisted, plots = _flooded(db_session_factory, 9301, poll_s=3600.0, commit_unsignalled=False)
    assert persisted == ["recommendation"]  # the poll (an hour) cannot have brought it
    assert plots < 200  # promptly: within a queue or two of plot samples


def test_an_unsignalled_event_goes_out_at_the_poll_despite_the_flood(
    db_session_factory: sessionmaker[Session],
) -> None:
    persisted, _ = _flooded(db_session_factory, 9302, poll_s=0.05, commit_unsignalled=True)
    assert persisted == ["recommendation"]
