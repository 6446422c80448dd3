"""The bounded admission of SSE connects: a few turns, a short wait, then 503 + Retry-After."""

from __future__ import annotations

import asyncio
from concurrent.futures import ThreadPoolExecutor

import pytest
from starlette.exceptions import HTTPException

from gaitloop.web.sse import RETRY_AFTER_S, StreamAdmission


def _run(coro):  # type: ignore[no-untyped-def]
    # in a thread of its own: a browser test earlier in the run may leave an event loop
    # running in the main thread (Playwright's sync API), where asyncio.run refuses to start
    with ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, coro).result()


def test_beyond_the_turns_a_connect_waits_briefly_then_is_refused_with_retry_after() -> None:
    async def scenario() -> None:
        gate = StreamAdmission(2, 2, wait_s=0.05, waiters=4)
        a, b = await gate.enter(), await gate.enter()
        with pytest.raises(HTTPException) as refused:
            await gate.enter()  # both turns taken: waits 50 ms, then 503
        assert refused.value.status_code == 503
        wait = int(refused.value.headers["Retry-After"])
        assert RETRY_AFTER_S[0] <= wait <= RETRY_AFTER_S[1]
        # a turn given back admits a waiter (once: release is idempotent)
        waiter = asyncio.create_task(gate.enter())
        await asyncio.sleep(0.01)
        a.release()
        a.release()
        c = await waiter
        with pytest.raises(HTTPException):
            await gate.enter()
        b.release()
        c.release()
        assert gate.refused == 2
        d, e = await gate.enter(), await gate.enter()
        d.release()
        e.release()

    _run(scenario())


def test_too_many_waiting_are_refused_at_once() -> None:
    async def scenario() -> None:
        gate = StreamAdmission(1, 1, wait_s=5.0, waiters=2)
        held = await gate.enter()
        waiting = [asyncio.create_task(gate.enter()) for _ in range(2)]
        await asyncio.sleep(0.01)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        with pytest.raises(HTTPException) as refused:
            await gate.enter()
        assert loop.time() - t0 < 0.1 and refused.value.status_code == 503
        held.release()
        first = await waiting[0]
        first.release()
        (await waiting[1]).release()

    _run(scenario())


def test_turns_follow_the_pool_size() -> None:
    async def scenario() -> None:
        assert StreamAdmission.for_pool(30).connect_turns == 7  # PostgreSQL: 10 + 20
        assert StreamAdmission.for_pool(70).connect_turns == 16  # SQLite file: 50 + 20
        assert StreamAdmission.for_pool(5).connect_turns == 2

    _run(scenario())
