"""How steady a strategy's recommendations are: A → B → A moves in closed-loop trials.

A trial has an **A → B → A move** when some setting, at some visit t ≥ 2 of the trial, returns to
the value it had two visits before after having had another value in between:
u_t[k] = u_{t−2}[k] ≠ u_{t−1}[k] (physical settings, compared to 1e-6). One setting changes per
adaptation, so this is an adaptation that undoes the one before it on the same setting
(e.g. body-weight support 25 → 15 → 25 kg). Only the measured visits count (the trial's steps);
a stop is not a move.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .trials import TrialResult

__all__ = ["abab_share", "has_abab"]


def has_abab(trial: TrialResult) -> bool:
    """True when the trial has at least one A → B → A move (module docstring)."""
    u = [np.asarray(s.settings, float) for s in trial.steps]
    for a, b, c in zip(u, u[1:], u[2:], strict=False):
        back = np.isclose(c, a, rtol=0, atol=1e-6) & ~np.isclose(b, a, rtol=0, atol=1e-6)
        if back.any():
            return True
    return False


def abab_share(trials: Sequence[TrialResult]) -> float | None:
    """Share (in %) of the trials with at least one A → B → A move; None without trials."""
    if not trials:
        return None
    return 100.0 * sum(has_abab(t) for t in trials) / len(trials)
