"""What the viewer keeps per browser client and per trial (no viser import, no rendering).

* :class:`ClientState` — one browser tab: the trial it shows, its playback queue of samples,
  its view options (speed, ghost, landscape phase) and the handles of its scene nodes;
* :class:`TrialState` — one trial watched by one or more clients: its bus subscription, the
  recent samples (for the measured mean cycle), the latest :class:`~gaitloop.viz.feed.TrialView`
  and the ghost built from it.

Bus callbacks (publisher threads) append to the queues under :attr:`TrialState.lock`; everything
else runs on the viewer's worker thread.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from gaitloop.core.phases import Phase
from gaitloop.viz import kinematics as kin
from gaitloop.viz.feed import TrialView
from gaitloop.viz.ghost import Cycle

__all__ = ["NODE_ROOT", "STANDING", "ClientState", "Sample", "TrialState", "remove_nodes"]

NODE_ROOT = "/gaitloop"
STANDING = (0.0, 0.0, 0.0, 0.0)  # hip L, knee L, hip R, knee R (deg)
LAG_MAX_S = 2.0  # drop queued samples when playback is more than this behind the stream
LAG_KEEP_S = 0.3
RECENT_S = 12.0  # seconds of samples kept per trial for the measured mean cycle

Sample = tuple[float, float, float, float, float]  # gi (%), hip L, knee L, hip R, knee R (deg)


@dataclass(eq=False)
class ClientState:
    """One browser client (``client`` is viser's ClientHandle)."""

    client: Any
    trial_id: int | None = None
    requested: int | None = None  # trial chosen by path or dropdown, applied by the worker
    queue: deque = field(default_factory=lambda: deque(maxlen=4000))
    rate: float = 25.0  # Hz of the queued samples
    acc: float = 0.0  # fractional samples owed to playback
    sample: Sample = (0.0,) + STANDING
    speed: float = 1.0
    show_ghost: bool = True
    ghost_beside: bool = True
    phase: Phase = Phase.HS
    handles: dict[str, Any] = field(default_factory=dict)
    colors: dict[str, tuple] = field(default_factory=dict)
    gui: dict[str, Any] = field(default_factory=dict)
    seg: kin.Segments | None = None
    body_key: Any = None  # (height) the leg nodes were built for
    landscape_key: Any = None
    ghost_key: Any = None
    info_key: Any = None
    options: dict[str, int | None] = field(default_factory=dict)
    ready: bool = False
    token: str | None = None  # the app session cookie sent with the websocket handshake
    allowed: bool | None = None  # may watch trials (None: not checked yet); see viz.access
    checked_at: float = 0.0  # monotonic time of the last sign-in check

    def advance(self, dt: float) -> None:
        """Play ``dt`` seconds (× :attr:`speed`) of queued samples into :attr:`sample`.

        When more than ``LAG_MAX_S`` of samples wait (a fast virtual trial), skip ahead to the
        last ``LAG_KEEP_S``; an owed fraction above two samples is dropped (no catch-up burst).
        """
        q = self.queue
        if not q:
            return
        rate = max(self.rate, 1.0)
        if len(q) > LAG_MAX_S * rate:  # far behind: skip ahead
            for _ in range(len(q) - int(LAG_KEEP_S * rate)):
                q.popleft()
        self.acc += dt * rate * self.speed
        n = min(int(self.acc), len(q))
        self.acc -= n
        if self.acc > 2.0:
            self.acc = 0.0
        for _ in range(n):
            self.sample = q.popleft()


@dataclass(eq=False)
class TrialState:
    """One watched trial."""

    trial_id: int
    sub: Any = None
    clients: set = field(default_factory=set)
    recent: deque = field(default_factory=lambda: deque(maxlen=int(RECENT_S * 50)))
    view: TrialView | None = None
    ghost: Cycle | None = None
    ghost_for: Any = None  # (step, setting, to) the ghost was built for
    ghost_tried: float = 0.0
    dirty: bool = True
    refreshed_at: float = 0.0
    lock: threading.Lock = field(default_factory=threading.Lock)


def remove_nodes(cv: ClientState, prefixes: tuple[str, ...]) -> None:
    """Remove the client's scene nodes whose handle key starts with one of ``prefixes``."""
    for k in [k for k in cv.handles if k.startswith(prefixes)]:
        handle = cv.handles.pop(k)
        if hasattr(handle, "remove"):
            handle.remove()
