"""The ghost of a trial's proposed settings: which cycle the translucent legs walk.

For the open recommendation of the trial's current step (not a stop), the ghost is
:func:`~gaitloop.viz.ghost.simulated_cycle` for a virtual trial (the simulator walks the trial's
virtual body under the proposed settings) and otherwise :func:`~gaitloop.viz.ghost.model_ghost`
on the mean of the recently measured cycles (none until they cover a gait cycle; the viewer then
retries). A ghost is kept while the recommendation (step, setting, target value) stays.
"""

from __future__ import annotations

import logging

import numpy as np

from gaitloop.viz.ghost import CHANNELS, mean_cycle, model_ghost, simulated_cycle
from gaitloop.viz.state import TrialState

log = logging.getLogger("gaitloop.viewer")

__all__ = ["update_ghost", "wants_ghost"]


def _open_change(t: TrialState) -> dict | None:
    """The open recommendation if it proposes a change (not a stop), else None."""
    rec = t.view.recommendation if t.view is not None else None
    return rec if rec and not rec.get("stop") and rec.get("setting") else None


def update_ghost(t: TrialState, now: float) -> None:
    """Set ``t.ghost`` for the open recommendation (``now``: monotonic s, for the retry)."""
    t.ghost_tried = now
    view = t.view
    rec = _open_change(t)
    if view is None or rec is None:
        t.ghost, t.ghost_for = None, None
        return
    key = (view.step_index, rec.get("setting"), rec.get("to"))
    if t.ghost_for == key and t.ghost is not None:
        return
    ghost = None
    try:
        if view.device == "virtual" and view.body is not None:
            ghost = simulated_cycle(view.body, rec["proposed"], seed=t.trial_id)
        elif view.model is not None:
            with t.lock:
                rows = np.asarray(t.recent, dtype=float)
            current = None
            if rows.size:
                current = mean_cycle(rows[:, 0], {c: rows[:, i + 1]
                                                  for i, c in enumerate(CHANNELS)})
            if current is not None:
                ghost = model_ghost(current, view.model, rec)
    except Exception:
        log.exception("ghost for trial %s failed", t.trial_id)
    t.ghost = ghost
    t.ghost_for = key if ghost is not None else None  # without data yet: try again soon


def wants_ghost(t: TrialState) -> bool:
    """True while a change is proposed but no ghost exists yet (an external trial waiting for
    a measured cycle)."""
    return bool(t.ghost is None and _open_change(t))
