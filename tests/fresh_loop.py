"""Run a coroutine to completion on an event loop of its own, in a thread of its own.

Sync Playwright (the browser tests) leaves an event loop running on the main thread of the test
process, where ``asyncio.run`` then refuses to start; a test's own loop on a fresh thread never
meets it, whatever order the tests run in.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Coroutine
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

T = TypeVar("T")


def run_async(make_coro: Callable[[], Coroutine[Any, Any, T]]) -> T:
    """``asyncio.run(make_coro())`` on a fresh thread; the coroutine is made on that thread."""
    with ThreadPoolExecutor(1) as pool:
        return pool.submit(lambda: asyncio.run(make_coro())).result()
