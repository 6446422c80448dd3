"""Candidate moves of the forward strategy (:mod:`gaitloop.core.forward`) and its steps towards a
target: the subject-IPG estimate (pooled over the trial's visits), the population mean, a
visited setting (revert, walk back to the best-rated visit).

A candidate is (setting index, direction ±1, grid steps n ≥ 1, physical settings after the move
(7,)); one setting changes per adaptation. Pure functions, no I/O.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .control import StepContext, effective_range, feasible_step
from .forward_adapt import is_visited
from .forward_model import ForwardConfig
from .ipg_model import IpgModel
from .settings import SETTING_KEYS, SETTINGS, as_array, denormalise, normalise

__all__ = [
    "Candidate",
    "MedianIpg",
    "candidates",
    "mean_reversion_step",
    "pooled_ipg",
    "return_candidate",
    "revert_candidate",
    "subject_body",
    "target_step",
]

_SPAN = np.array([s.span for s in SETTINGS])
_STEP = np.array([s.step for s in SETTINGS])

Candidate = tuple[int, int, int, np.ndarray]  # (setting index, direction, grid steps, physical (7,))


def candidates(ctx: StepContext, cfg: ForwardConfig, seen: Sequence[np.ndarray] = ()) -> list[Candidate]:
    """Feasible moves; with ``seen`` (visited settings), moves leading back to them are left out."""
    current = as_array(ctx.settings)
    out = []
    for k, key in enumerate(SETTING_KEYS):
        if key in ctx.locked:
            continue
        for d in (1, -1):
            u = current.copy()
            for n in range(1, cfg.max_steps[k] + 1):
                t = feasible_step(key, d, u, locked=ctx.locked, bounds=ctx.bounds)
                if t is None:
                    break
                u = u.copy()
                u[k] = t
                if n >= cfg.min_steps[k] and not is_visited(u, seen):
                    out.append((k, d, n, u))
    return out


def return_candidate(ctx: StepContext, cfg: ForwardConfig, target: np.ndarray) -> Candidate | None:
    """One single-setting move towards the visited settings ``target``: the unlocked setting with
    the largest gap in grid steps, as many steps as the gap (≤ ``max_steps``); None when none."""
    current = as_array(ctx.settings)
    gap = (target - current) / _STEP
    for k in np.argsort(-np.abs(gap), kind="stable"):
        n = round(float(abs(gap[k])))
        if n < 1:
            return None
        lo, hi = effective_range(SETTING_KEYS[k], ctx.bounds)
        if SETTING_KEYS[k] in ctx.locked:
            continue
        n = min(n, cfg.max_steps[k])
        u = current.copy()
        u[k] = target[k] if n == round(float(abs(gap[k]))) else current[k] + np.sign(gap[k]) * n * _STEP[k]
        if lo - 1e-9 <= u[k] <= hi + 1e-9:
            return (int(k), 1 if gap[k] > 0 else -1, n, u)
    return None


def revert_candidate(ctx: StepContext, target: np.ndarray) -> Candidate | None:
    """The single-setting move back to ``target`` when locks and bounds allow it."""
    current = as_array(ctx.settings)
    k = int(np.flatnonzero(~np.isclose(current, target, rtol=0, atol=1e-6))[0])
    lo, hi = effective_range(SETTING_KEYS[k], ctx.bounds)
    if SETTING_KEYS[k] in ctx.locked or not (lo - 1e-9 <= target[k] <= hi + 1e-9):
        return None
    n = round(float(abs(target[k] - current[k]) / _STEP[k]))
    return (k, 1 if target[k] > current[k] else -1, max(n, 1), target.copy())


class MedianIpg:
    """The median estimate of several IPG models (``target_bagged``)."""

    def __init__(self, models: Sequence[IpgModel]) -> None:
        self.models = list(models)

    def predict(self, x48: np.ndarray, s_norm: np.ndarray,
                body: tuple[float, float] | None = None) -> np.ndarray:
        return np.median([mdl.predict(x48, s_norm, body) for mdl in self.models], axis=0)


def subject_body(ctx: StepContext) -> tuple[float, float] | None:
    """(height m, mass kg) of the trial's subject, None unless the context carries both."""
    if ctx.height_m is None or ctx.mass_kg is None:
        return None
    return float(ctx.height_m), float(ctx.mass_kg)


def pooled_ipg(ipg: IpgModel, scale: Any, ctx: StepContext, last: int = 0, best: int = 0,
               body: tuple[float, float] | None = None) -> np.ndarray:
    """Normalised IPG estimate (7,) averaged over the trial's visits with features (the ``last``
    ones only when > 0); ``body`` (height m, mass kg) selects the estimator with covariates
    (:meth:`IpgModel.predict`)."""
    visits = [(v.features, v.settings, v.ratings) for v in ctx.history if v.features is not None]
    visits.append((ctx.features, ctx.settings, ctx.ratings))
    if best and all(r is not None for _, _, r in visits):  # the best-rated ones (latest on ties)
        rank = sorted(range(len(visits)), key=lambda i: (int(np.sum(visits[i][2])), i))
        visits = [visits[i] for i in sorted(rank[-best:])]
    elif last > 0:
        visits = visits[-last:]
    return np.mean([ipg.predict(scale(np.asarray(f, float)).reshape(-1), normalise(as_array(u)), body)
                    for f, u, _ in visits], axis=0)


def target_step(est_norm: np.ndarray, current: np.ndarray, cfg: ForwardConfig,
                 cands: list[Candidate], gains: np.ndarray, mean_norm: np.ndarray | None,
                 strict: np.ndarray | None = None) -> Candidate | None:
    """The candidate towards the IPG estimate: the setting with the largest gap in grid steps
    (> ``target_tol``), as many grid steps as the rounded gap allows; None when within
    tolerance everywhere (or nothing feasible goes there). ``target_weight`` shrinks the
    estimate towards the population mean per setting; a candidate whose utility gain is below
    −``target_veto`` is skipped (the reward models veto it). Settings marked ``strict`` (7,) bool
    (their estimate was bounded by the trial's ratings) do not move past the target by more than
    half a grid step. A setting whose gap is below ``target_min_gap`` (grid steps, scalar or
    (7,)) is passed over (round 7 gate); None when no setting qualifies."""
    est = np.asarray(est_norm, float)
    min_gap = np.broadcast_to(np.asarray(cfg.target_min_gap, float), _STEP.shape)
    if mean_norm is not None:
        est = mean_norm + np.asarray(cfg.target_weight, float) * (est - mean_norm)
    gap = (denormalise(est) - current) / _STEP
    gain_of = {id(c): g for c, g in zip(cands, gains, strict=True)}
    for k in np.argsort(-np.abs(gap), kind="stable"):
        if abs(gap[k]) <= cfg.target_tol:
            return None
        if abs(gap[k]) < min_gap[k]:
            continue
        d = 1 if gap[k] > 0 else -1
        ok = [c for c in cands if c[0] == k and c[1] == d
              and (cfg.target_veto is None or gain_of[id(c)] >= -cfg.target_veto)
              and (strict is None or not strict[k] or c[2] <= abs(gap[k]) + 0.5)]
        if ok:
            return min(ok, key=lambda c: (abs(c[2] - abs(gap[k])), c[2]))
    return None


def mean_reversion_step(current: np.ndarray, target: np.ndarray, cands: list[Candidate]) -> Candidate | None:
    """The feasible candidate of the smallest size that moves the setting with the largest
    range-normalised gap towards ``target`` (None when every gap is within half a step)."""
    gap = (target - current) / _SPAN
    gap[np.abs(target - current) <= 0.5 * _STEP + 1e-9] = 0.0
    for k in np.argsort(-np.abs(gap), kind="stable"):
        if gap[k] == 0.0:
            return None
        d = 1 if gap[k] > 0 else -1
        ok = sorted((c for c in cands if c[0] == k and c[1] == d), key=lambda c: c[2])
        if ok:
            return ok[0]
    return None


