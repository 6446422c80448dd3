"""What the trial's own ratings and visits tell the forward strategy about this subject.

In a closed-loop trial the therapist rates the four phases of every walk; the strategy sees them
in :class:`~gaitloop.core.recommendation.StepContext` (``ratings`` of the current walk, ``history``
of earlier visits). The population reward models rank nearby settings of a *new* subject only
moderately well, so the ratings correct them:

* **offset per phase**: the reward model's hinge boundaries put rating l at r ∈ [l − ½, l + ½]
  (open-ended at 1 and S, eq. 5 of the paper); the residual of a visit is the signed distance from
  r_j(x) to its rating's interval (0 inside), and the phase's offset is the mean residual over the
  rated visits shrunk towards 0 with ``prior`` pseudo-visits: b_j = Σ e_j / (n + prior);
* **visited settings**: the trial's visits; a move back to one of them is never proposed, so no
  move undoes a recent one (A → B → A) without new evidence;
* **patience**: how many rated walks in a row have not raised the ratings sum above the best
  of the trial so far.

Pure functions (no I/O); units: physical settings (7,), ratings 1..3 in PHASES order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..recommendation import StepContext

__all__ = ["is_visited", "rated_levels", "rating_residuals", "subject_offsets", "visited",
           "walks_without_improvement"]


def rated_levels(ratings: np.ndarray, levels: int) -> np.ndarray:
    """Ratings 1..3 on the reward models' scale 1..S (S = 2: 3 → 2, else 1)."""
    r = np.asarray(ratings, dtype=int)
    return np.where(r >= 3, 2, 1) if levels == 2 else r


def rating_residuals(r_pred: np.ndarray, levels_obs: np.ndarray, levels: int) -> np.ndarray:
    """Signed distance of predicted rewards (…, 4) to the interval of the observed levels."""
    lv = np.asarray(levels_obs, dtype=float)
    lo = np.where(lv <= 1, -np.inf, lv - 0.5)
    hi = np.where(lv >= levels, np.inf, lv + 0.5)
    r = np.asarray(r_pred, dtype=float)
    return np.clip(r, lo, hi) - r


def _rated(ctx: StepContext) -> list[tuple[np.ndarray, np.ndarray]]:
    """(raw features (4, 12), ratings (4,)) of every rated visit with features, current last."""
    out = [(np.asarray(v.features), np.asarray(v.ratings)) for v in ctx.history
           if v.ratings is not None and v.features is not None]
    if ctx.ratings is not None:
        out.append((np.asarray(ctx.features), np.asarray(ctx.ratings)))
    return out


def subject_offsets(
    ctx: StepContext,
    reward_of: Callable[[np.ndarray], np.ndarray],
    levels: int,
    prior: float,
) -> np.ndarray:
    """Per-phase reward offset b (4,) for this subject (module docstring).

    Args:
        reward_of: raw features (4, 12) → predicted rewards (4,) of one model.
        levels: S of those reward models.
        prior: pseudo-visits of zero residual (shrinkage); ≥ 0.
    """
    rows = _rated(ctx)
    if not rows:
        return np.zeros(4)
    e = np.array([rating_residuals(reward_of(x), rated_levels(r, levels), levels) for x, r in rows])
    return e.sum(axis=0) / (len(rows) + max(prior, 0.0))


def visited(ctx: StepContext) -> list[np.ndarray]:
    """Physical settings (7,) of every visit of the trial, the current one last."""
    return [np.asarray(v.settings, float) for v in ctx.history] + [np.asarray(ctx.settings, float)]


def is_visited(settings: np.ndarray, seen: Sequence[np.ndarray]) -> bool:
    """True when ``settings`` (7,) equals one of ``seen`` (to 1e-6 in physical units)."""
    u = np.asarray(settings, float)
    return any(np.allclose(u, np.asarray(s, float), rtol=0, atol=1e-6) for s in seen)


def walks_without_improvement(ctx: StepContext) -> int:
    """Rated walks of the trial (history, then the current walk; unrated ones are skipped) after
    the last one whose ratings sum was above that of every rated walk before it (the first rated
    walk sets the first best). 0 without ratings. Example: sums 8, 9, 9, 8, 9 → 3."""
    sums = [int(np.sum(v.ratings)) for v in ctx.history if v.ratings is not None]
    if ctx.ratings is not None:
        sums.append(int(np.sum(ctx.ratings)))
    best, since = None, 0
    for total in sums:
        if best is None or total > best:
            best, since = total, 0
        else:
            since += 1
    return since
