"""Candidate moves of the forward strategy and its step towards the subject-IPG estimate.

One setting changes per adaptation, by one or more device grid steps. Pure functions, no I/O;
settings are physical (7,) in SETTINGS order unless a name says normalised.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..control import feasible_step
from ..recommendation import StepContext
from ..settings import SETTING_KEYS, SETTING_STEPS, as_array, denormalise, normalise
from .adapt import is_visited
from .config import ForwardConfig
from .ipg import IpgModel

__all__ = ["Candidate", "candidates", "pooled_ipg", "subject_body", "target_step"]


@dataclass(frozen=True, eq=False)
class Candidate:
    """One move: setting ``setting`` (index in SETTINGS order) by ``steps`` ≥ 1 grid steps in
    ``direction`` (±1); ``proposed`` the physical settings (7,) after it."""

    setting: int
    direction: int
    steps: int
    proposed: np.ndarray

    @property
    def key(self) -> tuple[int, int]:
        """(setting, direction): what the ensemble members vote on."""
        return self.setting, self.direction


def candidates(ctx: StepContext, cfg: ForwardConfig, seen: Sequence[np.ndarray] = ()) -> list[Candidate]:
    """Feasible moves (locks, device range, subject bounds) of ``min_steps``..``max_steps`` grid
    steps; moves leading to settings in ``seen`` are left out."""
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
                    out.append(Candidate(k, d, n, u))
    return out


def subject_body(ctx: StepContext) -> tuple[float, float] | None:
    """(height m, mass kg) of the trial's subject, None unless the context carries both."""
    if ctx.height_m is None or ctx.mass_kg is None:
        return None
    return float(ctx.height_m), float(ctx.mass_kg)


def pooled_ipg(ipg: IpgModel, scale: Callable[[np.ndarray], np.ndarray], ctx: StepContext,
               last: int = 0, body: tuple[float, float] | None = None) -> np.ndarray:
    """Normalised IPG estimate (7,) averaged over the trial's visits with features (the ``last``
    ones only when > 0); ``scale`` maps raw (4, 12) features to scaled ones; ``body`` (height m,
    mass kg) selects the estimator with covariates (:meth:`IpgModel.predict`)."""
    visits = [(v.features, v.settings) for v in ctx.history if v.features is not None]
    visits.append((ctx.features, ctx.settings))
    if last > 0:
        visits = visits[-last:]
    return np.mean([ipg.predict(scale(np.asarray(f, float)).reshape(-1), normalise(as_array(u)), body)
                    for f, u in visits], axis=0)


def target_step(est_norm: np.ndarray, current: np.ndarray, cfg: ForwardConfig,
                cands: Sequence[Candidate]) -> Candidate | None:
    """The candidate towards the IPG estimate (normalised (7,)): the setting with the largest gap
    in grid steps (> ``target_tol``) that has a candidate in its direction, with the number of
    grid steps nearest the gap (the smaller on ties); None when every gap is within tolerance."""
    gap = (denormalise(np.asarray(est_norm, float)) - current) / SETTING_STEPS
    for k in np.argsort(-np.abs(gap), kind="stable"):
        if abs(gap[k]) <= cfg.target_tol:
            return None
        d = 1 if gap[k] > 0 else -1
        ok = [c for c in cands if c.setting == k and c.direction == d]
        if ok:
            return min(ok, key=lambda c: (abs(c.steps - abs(gap[k])), c.steps))
    return None
