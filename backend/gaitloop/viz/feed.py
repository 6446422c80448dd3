"""What the viewer reads: domain objects handed over by a feed (no database in ``viz``).

:class:`ViewerFeed` is implemented by :class:`gaitloop.api.viewer_feed.DbViewerFeed`
(which opens its own short read-only sessions); tests may pass any object with the same two
methods. The viewer calls them from its own worker thread, never from the API's event loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

__all__ = ["TrialSummary", "TrialView", "ViewerFeed"]


@dataclass(frozen=True)
class TrialSummary:
    """A running trial as listed in the viewer's trial dropdown."""

    trial_id: int
    label: str


@dataclass(frozen=True)
class TrialView:
    """One trial as the viewer needs it.

    Attributes:
        trial_id, subject_code, height_m: who walks (segment lengths come from the height).
        device: "virtual" (the simulator walks a virtual body) or "external".
        state: running | finished | aborted.
        step_index: the current adaptation step.
        settings: physical settings now, by key.
        model: the trial's :class:`gaitloop.core.model.TrainedModel` (None without parameters).
        model_version: its version number.
        features: (4, 12) raw mean-of-legs features of the latest measurement, or None.
        recommendation: the open recommendation of the current step (its JSON form) or None.
        body: the simulator's virtual subject for virtual trials (None otherwise).
    """

    trial_id: int
    subject_code: str
    height_m: float
    device: str
    state: str
    step_index: int
    settings: dict[str, float]
    model: Any = None
    model_version: int | None = None
    features: np.ndarray | None = None
    recommendation: dict[str, Any] | None = None
    body: Any = None

    @property
    def label(self) -> str:
        return f"Trial {self.trial_id} · {self.subject_code}"


class ViewerFeed(Protocol):
    def live_trials(self) -> list[TrialSummary]:
        """Running trials, newest first."""

    def trial(self, trial_id: int) -> TrialView | None:
        """The trial, or None if it does not exist."""

    def may_watch(self, session_token: str | None) -> bool:
        """Whether the holder of this app session token may watch live trials."""
