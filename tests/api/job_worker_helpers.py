"""A job kind for the worker-fault tests, importable by a spawned worker (no pytest needed).

``block`` writes its worker's pid to ``<dir>/started-<job id>`` and waits until
``<dir>/release-<job id>`` exists (at most two minutes), so that a test knows when a job is
running in which process and decides when it may finish.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from gaitloop.runtime import jobs

KIND = "test_block"


def block(factory, job, progress) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    here = Path(job.params["dir"])
    (here / f"started-{job.id}.tmp").write_text(str(os.getpid()))
    (here / f"started-{job.id}.tmp").rename(here / f"started-{job.id}")
    release = here / f"release-{job.id}"
    deadline = time.monotonic() + 120.0
    while not release.exists():
        if time.monotonic() > deadline:
            raise TimeoutError(f"job {job.id} was never released")
        time.sleep(0.05)
    return {"pid": os.getpid()}


def register() -> None:
    jobs.register_kind(KIND, f"{__name__}:block")


def wait_for(condition, timeout_s: float, what: str, poll_s: float = 0.05):  # type: ignore[no-untyped-def]
    """``condition()``'s first truthy value within ``timeout_s``, else an AssertionError."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout_s} s: {what}")
        time.sleep(poll_s)
