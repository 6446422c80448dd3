"""The virtual Lokomat as a device: a thread that walks a virtual subject and pushes its samples
through the same ingest path a robot adapter uses (:meth:`TrialEngine.ingest`).

The virtual body of a database subject is derived from its pseudonymous code (a stable seed) with
the subject's recorded height, weight, age and sex; its hidden gait preferences are drawn by the
simulator and never stored in clinical tables.

Every setting is walked as ``simulate trials`` walks it (:func:`gaitloop.sim.trials.run_trial`):
the walk starts with a change to the initial settings, the measured walk is the first
``walk_s`` seconds after a change (transient + rated window), and the next change takes effect
at the device time the simulator applies it, right after that walk. While the clinician decides,
the device goes on streaming the same steady walk (for the live plot and the 3D view) without
moving the plant's clock, so a virtual trial replays a simulated one exactly (same seeds, same
recordings, same recommendations), however long the answers take in wall time.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gaitloop.core.protocol import WALK_S
from gaitloop.sim.plant import PlantConfig, VirtualLokomat
from gaitloop.sim.subjects import Subject as SimSubject
from gaitloop.sim.subjects import sample_subject

log = logging.getLogger("gaitloop.device")

__all__ = ["VirtualDevice", "body_seed", "virtual_body"]


def body_seed(code: str) -> int:
    """A stable 63-bit seed from a subject code."""
    return int.from_bytes(hashlib.sha256(code.encode()).digest()[:8], "little") >> 1


def virtual_body(
    code: str,
    height_cm: float | None = None,
    weight_kg: float | None = None,
    age_years: int | None = None,
    sex: str | None = None,
) -> SimSubject:
    """The simulator's subject for ``code``; recorded body data override the drawn ones."""
    body = sample_subject(np.random.default_rng(body_seed(code)), code)
    changes: dict[str, Any] = {}
    if height_cm is not None:
        changes["height_m"] = float(height_cm) / 100.0
    if weight_kg is not None:
        changes["mass_kg"] = float(weight_kg)
    if age_years is not None:
        changes["age"] = int(age_years)
    if sex in ("female", "male"):
        changes["sex"] = sex
    return dataclasses.replace(body, **changes) if changes else body


SampleSink = Callable[[dict[str, np.ndarray], float], None]
CommandPoll = Callable[[], tuple[np.ndarray | None, bool]]


class VirtualDevice:
    """Streams a :class:`VirtualLokomat` in chunks at ``speedup`` × real time.

    Args:
        body: the virtual subject.
        settings: initial physical settings (7,).
        seed: plant seed.
        sink: receives (channels, sample_rate) for each chunk.
        poll: called after each chunk; returns (new settings or None, stop?).
        speedup: 1 = real time.
        chunk_s: device seconds per chunk.
        walk_s: device seconds of the measured walk after each change (the trial engine's
            transient + measurement window).
    """

    def __init__(
        self,
        body: SimSubject,
        settings: np.ndarray,
        *,
        seed: int,
        sink: SampleSink,
        poll: CommandPoll,
        speedup: float = 1.0,
        chunk_s: float = 0.5,
        walk_s: float = WALK_S,
        config: PlantConfig | None = None,
    ) -> None:
        self.plant = VirtualLokomat(body, settings, seed=seed, config=config)
        self.plant.set_settings(settings)  # as the simulator: every walk starts with a change
        self.sink, self.poll = sink, poll
        self.speedup = float(speedup)
        self.chunk_n = max(1, int(round(chunk_s * self.plant.config.sample_rate)))
        self.walk_n = int(round(walk_s * self.plant.config.sample_rate))
        self._walked = 0  # samples of the measured walk since the last change
        self._ahead = 0  # samples streamed past the measured walk (the plant's clock stays)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gaitloop-virtual-device",
                                        daemon=True)
        self.error: BaseException | None = None

    def start(self) -> None:
        self._thread.start()

    def stop(self, wait: bool = True) -> None:
        self._stop.set()
        if wait and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        fs = self.plant.config.sample_rate
        t0 = time.monotonic()
        produced = 0
        try:
            while not self._stop.is_set():
                channels = self._next_chunk()
                produced += self.chunk_n
                self.sink(channels, fs)
                new_settings, stop = self.poll()
                if stop:
                    return
                if new_settings is not None:
                    self.plant.set_settings(new_settings)  # at the end of the measured walk
                    self._walked = self._ahead = 0
                due = t0 + produced / fs / self.speedup
                delay = due - time.monotonic()
                if delay > 0:
                    self._stop.wait(delay)
        except BaseException as exc:  # reported by the engine, never silently lost
            self.error = exc
            log.exception("virtual device stopped by an error")

    def _next_chunk(self) -> dict[str, np.ndarray]:
        """The next ``chunk_n`` samples: the measured walk first (the plant's clock advances),
        then the steady walk that follows it, read ahead without moving the clock."""
        n = min(self.chunk_n, self.walk_n - self._walked)
        if n == self.chunk_n:
            self._walked += n
            return self.plant.advance(n).channels
        parts = []
        if n > 0:  # a chunk that straddles the end of the measured walk
            parts.append(self.plant.advance(n).channels)
            self._walked += n
        rest = self.chunk_n - max(n, 0)
        parts.append(self.plant.samples(self.plant.clock + self._ahead, rest))
        self._ahead += rest
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
