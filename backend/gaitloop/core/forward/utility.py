"""The forward strategy's utility: predicted rewards of a measurement and the gain of a move.

Utility U(x) = Σ_j min(r_j(x_j), r* + cap), with r* the rating-3 boundary of the reward scale
(1.5 for S = 2, 2.5 for S = 3): a phase that is already good earns nothing for getting "better",
and a phase may not be sacrificed for another. With the trial's ratings, phases below 3 use the
reward corrected by the subject's offset, and phases rated 3 pay for a predicted drop instead.
Pure functions; rewards (…, 4) in PHASES order, on the reward models' scale 1..S.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..phases import PHASES
from ..reward import RewardModel
from .config import ForwardConfig

__all__ = ["boundary", "gains", "predicted_rewards"]


def boundary(levels: int) -> float:
    """r*, the reward at the lower edge of the rating-3 interval (S = ``levels``)."""
    return 1.5 if levels == 2 else 2.5


def predicted_rewards(rewards: Sequence[RewardModel], x48: np.ndarray) -> np.ndarray:
    """Rewards (4,) of one stacked scaled measurement (48,), or (n, 4) of (n, 48)."""
    x = np.asarray(x48, dtype=float)
    x = x.reshape(x.shape[:-1] + (len(PHASES), -1))
    return np.stack([np.asarray(rm.value(x[..., j, :])) for j, rm in enumerate(rewards)], axis=-1)


def gains(r_now: np.ndarray, r_c: np.ndarray, cfg: ForwardConfig, rstar: float,
          done: np.ndarray | None, offset: np.ndarray) -> np.ndarray:
    """Expected utility gain (n,) of each candidate from predicted rewards now (4,) and after
    each candidate (n, 4). Without ratings (``done`` None): Σ_j min(r_j, r* + cap). With them
    (``done`` (4,) bool, phase rated 3): phases below 3 gain min(r̂_j, hi_j) with
    r̂ = r + ``offset`` and hi_j = max(r* + cap, r̂_j(now) + cap); phases rated 3 earn nothing and
    pay ``keep_weight`` per unit of predicted drop."""
    if done is None:
        hi = rstar + cfg.cap
        return (np.minimum(r_c, hi) - np.minimum(r_now, hi)).sum(axis=1)
    now = r_now + offset
    hi = np.maximum(rstar + cfg.cap, now + cfg.cap)
    up = np.minimum(r_c + offset, hi) - np.minimum(now, hi)
    down = cfg.keep_weight * np.minimum(0.0, r_c - r_now)
    return np.where(done, down, up).sum(axis=1)
