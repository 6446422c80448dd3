"""SQLite writers of a process take turns; an urgent writer (the trial engine's recommendation
write) goes before the writers already waiting, and a waiter that times out passes its turn on."""

from __future__ import annotations

import sqlite3
import threading
import time

import pytest

from gaitloop.db.engine import _WriterQueue


def _until(cond, timeout_s: float = 5.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.001)


def _writer(q: _WriterQueue, name: str, urgent: bool, order: list[str]) -> threading.Thread:
    def run() -> None:
        info: dict = {}
        q.enter(info, urgent=urgent)
        order.append(name)
        q.leave(info)

    t = threading.Thread(target=run)
    t.start()
    return t


def test_an_urgent_writer_goes_before_those_already_waiting() -> None:
    q, order, holder = _WriterQueue(), [], {}
    q.enter(holder)
    first = _writer(q, "request 1", False, order)
    _until(lambda: q._waiting[1] == 1)
    second = _writer(q, "request 2", False, order)
    _until(lambda: q._waiting[1] == 2)
    urgent = _writer(q, "recommendation", True, order)
    _until(lambda: q._waiting[0] == 1)
    q.leave(holder)
    for t in (first, second, urgent):
        t.join(5)
    assert order[0] == "recommendation" and sorted(order[1:]) == ["request 1", "request 2"]


def test_a_waiter_that_times_out_does_not_keep_the_others_waiting() -> None:
    q, order, holder = _WriterQueue(timeout_s=0.05), [], {}
    q.enter(holder)
    with pytest.raises(sqlite3.OperationalError):
        q.enter({}, urgent=True)  # timed out behind the holder
    q._timeout_s = 5.0
    later = _writer(q, "request", False, order)
    _until(lambda: q._waiting[1] == 1)
    q.leave(holder)
    later.join(5)
    assert order == ["request"] and not q._held
