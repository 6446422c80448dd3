"""Live-plot samples for one event stream, at a bounded number of events per wall-clock second.

A device delivers chunks of samples (the virtual Lokomat: 0.5 s of walking each). At real time
that is two ``measurement`` events a second, and each chunk goes out as it comes. An accelerated
virtual device (up to 200×) delivers hundreds of chunks a second: one event each would flood every
subscriber's queue, the PostgreSQL NOTIFY channel and the browser, for a plot nobody can follow at
that speed. :class:`PlotFeed` merges consecutive chunks, already decimated for display, until
``min_interval_s`` of wall time has passed since the last event, so every sample still arrives, in
order, in fewer and larger events. A payload is also sent once it holds ``max_samples`` samples
per trace, so that it stays well inside one PostgreSQL NOTIFY (8000 bytes), which carries it to
the other app processes.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from gaitloop.core.signals import plot_payload

__all__ = ["PlotFeed"]


class PlotFeed:
    """Merges decimated chunks into at most one plot payload per ``min_interval_s`` (wall clock).

    Args:
        plot_hz: display rate the chunks are decimated to (:func:`plot_payload`), Hz.
        min_interval_s: least wall time between two payloads, s. At real time a 0.5 s chunk
            always goes out at once.
        max_samples: a payload with this many samples per trace goes out at once (100 at
            25 Hz: 4 s of walking, about 4 kB of JSON).
        clock: wall clock in seconds (monotonic).

    Not thread-safe: one feed per stream, called under the caller's lock.
    """

    def __init__(
        self, plot_hz: float = 25.0, min_interval_s: float = 0.1, max_samples: int = 100,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.plot_hz = float(plot_hz)
        self.min_interval_s = float(min_interval_s)
        self.max_samples = int(max_samples)
        self._clock = clock
        self._pending: dict[str, Any] | None = None
        self._last_sent: float | None = None

    def push(
        self, channels: Mapping[str, np.ndarray], sample_rate: float, **meta: Any
    ) -> dict[str, Any] | None:
        """Add one chunk; the merged payload to publish now, or None while it waits.

        ``meta`` (e.g. ``step``, ``progress``) describes the latest chunk; a merged payload
        carries the latest values.
        """
        chunk = {**plot_payload(channels, sample_rate, self.plot_hz), **meta}
        now = self._clock()
        pending = self._pending
        if pending is not None and pending["rate_hz"] != chunk["rate_hz"]:
            # samples of two rates cannot share a payload: what waits goes out, the chunk waits
            self._pending, self._last_sent = chunk, now
            return pending
        if pending is None:
            self._pending = waiting = chunk
        else:
            for key, value in chunk.items():
                if isinstance(value, list):
                    pending[key].extend(value)
                else:
                    pending[key] = value
            waiting = pending
        if (self._last_sent is not None and now - self._last_sent < self.min_interval_s
                and len(waiting["gait_index"]) < self.max_samples):
            return None
        self._pending, self._last_sent = None, now
        return waiting
