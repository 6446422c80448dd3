"""The event bus pieces the SSE fan-out relies on: whole events after commit (with the stream's
previous id), overflow that falls back to the table, and NOTIFY batching of plot events."""

from __future__ import annotations

import asyncio
import json

from sqlalchemy.orm import Session, sessionmaker

from gaitloop.runtime import events
from gaitloop.runtime.pg_bus import MAX_PAYLOAD, pack_ephemeral
from tests.fresh_loop import run_async


def test_persisted_events_carry_their_predecessor_and_wait_for_commit(
    db_session_factory: sessionmaker[Session],
) -> None:
    bus = events.InProcessBus()
    previous = events.configure_bus(bus)
    got: list[events.Persisted] = []
    stream = events.trial_stream(9001)
    try:
        sub = events.subscribe_callback([stream], got.append)
        with db_session_factory() as db:
            first = events.publish(db, stream, "a", {"n": 1})
            events.publish(db, events.trial_stream(9002), "other", {})  # another stream
            second = events.publish(db, stream, "b", {"n": 2})
            assert got == []  # nothing before the commit
            db.commit()
        with db_session_factory() as db:
            events.publish(db, stream, "rolled back", {})
            db.rollback()
        assert [(g.id, g.prev, g.kind) for g in got] == [(first.id, 0, "a"),
                                                         (second.id, first.id, "b")]
        assert [json.loads(g.data) for g in got] == [{"n": 1}, {"n": 2}]
        bus.registry.remove(sub)
    finally:
        events.configure_bus(previous)


def test_a_full_queue_drops_plot_samples_and_flags_lost_persisted_events() -> None:
    async def run() -> tuple[bool, int, bool]:
        sub = events.Subscription(["s"], maxsize=1)
        sub.deliver(events.Ephemeral("s", "measurement", {"x": [1]}))
        sub.deliver(events.Ephemeral("s", "measurement", {"x": [2]}))  # dropped, no flag
        await asyncio.sleep(0)
        flagged_by_plot = sub.lagged
        sub.deliver(events.Persisted("s", 7, 0, "recommendation", {}, "{}"))
        await asyncio.sleep(0)
        return flagged_by_plot, sub.queue.qsize(), sub.lagged

    flagged_by_plot, size, lagged = run_async(run)
    assert not flagged_by_plot and size == 1
    assert lagged  # the SSE stream re-reads the table instead


def test_plot_events_are_packed_into_few_notifications_in_order() -> None:
    items = [(f"trial:{i % 3}", "measurement", json.dumps({"i": i, "v": [0.5] * 40}))
             for i in range(60)]
    payloads = pack_ephemeral(items, "me")
    assert 1 < len(payloads) < len(items)
    assert all(len(p.encode()) <= MAX_PAYLOAD and p.startswith("Eme\n") for p in payloads)
    lines = [line for p in payloads for line in p.split("\n")[1:]]
    assert lines == [f"{s} {k} {d}" for s, k, d in items]
    huge = [("trial:1", "measurement", "x" * (MAX_PAYLOAD + 1)), items[0]]
    assert [p.split("\n")[1:] for p in pack_ephemeral(huge, "me")] == [
        [f"{items[0][0]} {items[0][1]} {items[0][2]}"]]
