"""Per-subject adaptation of the forward strategy from the trial's own ratings (issue 9).

In a closed-loop trial the therapist rates the four phases after every adaptation; the strategy
sees them in :class:`~gaitloop.core.control.StepContext` (``ratings`` of the current walk,
``history`` of earlier visits). The population reward models rank nearby settings of a *new*
subject only moderately well (docs/recommender.md), so the ratings correct them:

* **offset per phase**: the reward model's hinge boundaries put rating l at r ∈ [l − ½, l + ½]
  (open-ended at 1 and S, eq. 5 of the paper); the residual of a visit is the signed distance from
  r_j(x) to its rating's interval (0 inside), and the phase's offset is the mean residual over the
  rated visits shrunk towards 0 with ``prior`` pseudo-visits: b_j = Σ e_j / (n + prior);
* **phases rated 3 are not pursued** (``rated`` mask): the utility earns nothing there and pays for a
  predicted drop (see ``core.forward``);
* **revert**: when the ratings sum fell by at least ``drop`` after the last single-setting step,
  the step is undone (back to the visited settings), and
* **no revisits**: a candidate that leads to settings already visited in this trial is not proposed
  (so a reverted step is never proposed again and the strategy does not oscillate);
* **stop when rated physiological**: all four phases rated 3 (the paper's criterion).

Pure functions (no I/O); units: physical settings (7,), ratings 1..3 in PHASES order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from .control import StepContext

__all__ = ["best_visit", "estimate_bounds", "rated_levels", "rating_residuals", "revert_target", "subject_offsets",
           "visited"]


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


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=0, atol=1e-6))


def visited(ctx: StepContext) -> list[np.ndarray]:
    """Physical settings (7,) of every visit of the trial, the current one last."""
    return [np.asarray(v.settings, float) for v in ctx.history] + [np.asarray(ctx.settings, float)]


def revert_target(ctx: StepContext, drop: int) -> np.ndarray | None:
    """Settings to go back to when the last step made the ratings sum fall by ≥ ``drop``.

    None when ``drop`` ≤ 0, there is no rated previous visit, the last move changed more or fewer
    than one setting, or the current settings were themselves reached by going back (to a visit
    before the previous one: a revert is never reverted)."""
    if drop <= 0 or ctx.ratings is None or not ctx.history:
        return None
    prev = ctx.history[-1]
    if prev.ratings is None:
        return None
    if int(np.sum(prev.ratings)) - int(np.sum(ctx.ratings)) < drop:
        return None
    now, before = np.asarray(ctx.settings, float), np.asarray(prev.settings, float)
    if int(np.sum(~np.isclose(now, before, rtol=0, atol=1e-6))) != 1:
        return None
    if any(_same(v.settings, now) for v in ctx.history[:-1]):
        return None
    return before.copy()


def is_visited(settings: np.ndarray, seen: Sequence[np.ndarray]) -> bool:
    """True when ``settings`` (7,) equals one of ``seen``."""
    return any(_same(settings, s) for s in seen)


def estimate_bounds(ctx: StepContext, drop: int, rise: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Per-setting bounds (lo, hi), physical (7,) each, on the subject's IPG from the trial's
    own single-setting steps (the ratings-based correction of the IPG estimate).

    A step of setting k from a to b (b > a) after which the ratings sum fell by ≥ ``drop`` says
    the IPG of k is not above a (hi_k = a; mirrored for b < a); with ``rise`` > 0 a step after
    which it rose by ≥ ``rise`` says it is at least b (lo_k = b). The latest such step of a
    setting replaces earlier evidence about it; steps back to settings visited before (reverts)
    are not evidence. ±inf where nothing was learnt; all ±inf when ``drop`` ≤ 0."""
    lo, hi = np.full(7, -np.inf), np.full(7, np.inf)
    if drop <= 0:
        return lo, hi
    seq = [(np.asarray(v.settings, float), v.ratings) for v in ctx.history]
    seq.append((np.asarray(ctx.settings, float), ctx.ratings))
    for i in range(1, len(seq)):
        (a, ra), (b, rb) = seq[i - 1], seq[i]
        if ra is None or rb is None or any(_same(b, s) for s, _ in seq[:i]):
            continue
        moved = np.flatnonzero(~np.isclose(a, b, rtol=0, atol=1e-6))
        if moved.size != 1:
            continue
        k = int(moved[0])
        up = b[k] > a[k]
        change = int(np.sum(rb)) - int(np.sum(ra))
        if change <= -drop:
            lo[k], hi[k] = (-np.inf, a[k]) if up else (a[k], np.inf)
        elif rise > 0 and change >= rise:
            lo[k], hi[k] = (b[k], np.inf) if up else (-np.inf, b[k])
    return lo, hi


def best_visit(ctx: StepContext, drop: int) -> np.ndarray | None:
    """Settings (7,) of the trial's best-rated visit (largest ratings sum, the latest on ties)
    when the current ratings sum is at least ``drop`` below it; None otherwise, when ``drop`` ≤ 0
    or without ratings. The strategy then walks back there (one setting per adaptation)."""
    if drop <= 0 or ctx.ratings is None:
        return None
    rated = [(int(np.sum(v.ratings)), np.asarray(v.settings, float)) for v in ctx.history
             if v.ratings is not None]
    if not rated:
        return None
    top = max(total for total, _ in rated)
    if top - int(np.sum(ctx.ratings)) < drop:
        return None
    return [u for total, u in rated if total == top][-1].copy()
