"""Baseline recommenders that need the simulator's knowledge: Table VI heuristics and an oracle.

Both implement core's recommender interface (``.name`` and ``.recommend(ctx)`` with
``ctx`` a :class:`gaitloop.core.control.StepContext`: features, settings (7,) physical, locked,
bounds, step_index, observations). They build their one-step result with core's public helper
``gaitloop.core.control.step_recommendation`` so that range, bounds and locks are respected exactly
as for the paper's method (the first feasible option is taken, the others are fallbacks).

* ``HeuristicRecommender``: the therapists' rules of Table VI (right column) applied to the
  observations the therapist reports (``ctx.observations``: name → salience 0..1, strongest
  first): the first rule setting that can move in the rule's direction; stop when nothing is
  observed.
* ``OracleRecommender``: knows the subject's hidden optimum (its IPG) and steps the setting that is
  the most grid steps away from it by one grid step; stops on arrival.
* ``JumpOracleRecommender`` (``oracle_jump``): the same knowledge with ``forward``'s move sizes:
  the setting with the largest gap moves by the whole rounded gap (at most ``max_steps`` grid
  steps), and it stops when the therapist rated all four phases 3, as ``forward`` does. It is the
  reference for what a strategy with multi-step moves could show on the ratings if its estimate of
  the subject's IPG were exact.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from gaitloop.core.control import feasible_step, step_recommendation
from gaitloop.core.forward import ForwardConfig
from gaitloop.core.settings import SETTING_KEYS, SETTINGS

from .protocols import HEURISTIC_RULES

__all__ = ["HeuristicRecommender", "JumpOracleRecommender", "OracleRecommender", "can_move"]


def can_move(
    settings: np.ndarray,
    key: str,
    direction: int,
    locked: Sequence[str] = (),
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> bool:
    """True when ``key`` is not locked and one step in ``direction`` stays in range and bounds."""
    if key in locked or direction == 0:
        return False
    i = SETTING_KEYS.index(key)
    spec = SETTINGS[i]
    new = float(settings[i]) + direction * spec.step
    lo, hi = (bounds or {}).get(key, (spec.lo, spec.hi))
    return max(lo, spec.lo) - 1e-9 <= new <= min(hi, spec.hi) + 1e-9


def _step(ctx, strategy: str, options: Sequence[tuple[str, int]]):
    key, direction = options[0] if options else (None, 0)
    return step_recommendation(ctx, key, direction, fallbacks=list(options[1:]), strategy=strategy)


class HeuristicRecommender:
    """Table VI heuristic rules (what an experienced therapist would do)."""

    name = "heuristic"

    def recommend(self, ctx):
        seen = dict(ctx.observations or {})
        options = [r for obs in sorted(seen, key=lambda k: -seen[k]) for r in HEURISTIC_RULES.get(obs, ())]
        return _step(ctx, self.name, options)


class OracleRecommender:
    """Steps towards the hidden optimum ``target`` (physical settings (7,)), largest gap first."""

    name = "oracle"

    def __init__(self, target: np.ndarray) -> None:
        self.target = np.asarray(target, dtype=float)

    def recommend(self, ctx):
        settings = np.asarray(ctx.settings, dtype=float)
        gaps = (self.target - settings) / np.array([s.step for s in SETTINGS])
        order = [i for i in np.argsort(-np.abs(gaps), kind="stable") if abs(gaps[i]) >= 0.5]
        return _step(ctx, self.name, [(SETTING_KEYS[i], int(np.sign(gaps[i]))) for i in order])


class JumpOracleRecommender:
    """Steps towards the hidden optimum ``target`` (physical (7,)) with multi-step moves.

    The setting with the largest gap in grid steps (≥ 0.5) moves by round(|gap|) grid steps, at
    most ``max_steps[k]`` (per setting, SETTINGS order; None: ``forward``'s default
    ``ForwardConfig.max_steps``, 2 grid steps, BWS 3), fewer where the device
    range, the subject's bounds or a lock end the move; the next-largest gap when a setting cannot
    move at all. Stops ("rated_physiological") when the therapist rated all four phases 3,
    ("converged") when every gap is below half a grid step; "blocked" when nothing can move. ``stop_when_rated=False`` leaves
    out the rated-3 stop (with ``max_steps`` all 1 it then moves as ``OracleRecommender``).
    """

    name = "oracle_jump"

    def __init__(self, target: np.ndarray, max_steps: Sequence[int] | None = None, *,
                 stop_when_rated: bool = True) -> None:
        self.target = np.asarray(target, dtype=float)
        max_steps = ForwardConfig().max_steps if max_steps is None else max_steps
        if len(max_steps) != len(SETTINGS) or min(max_steps) < 1:
            raise ValueError("max_steps needs one positive count per setting")
        self.max_steps = tuple(int(n) for n in max_steps)
        self.stop_when_rated = bool(stop_when_rated)

    def recommend(self, ctx):
        current = np.asarray(ctx.settings, dtype=float)
        if (self.stop_when_rated and ctx.ratings is not None
                and np.all(np.asarray(ctx.ratings) >= 3)):
            return replace(step_recommendation(ctx, None, 0, strategy=self.name),
                           reason="rated_physiological")
        gaps = (self.target - current) / np.array([s.step for s in SETTINGS])
        order = [i for i in np.argsort(-np.abs(gaps), kind="stable") if abs(gaps[i]) >= 0.5]
        for i in order:
            key, direction = SETTING_KEYS[i], int(np.sign(gaps[i]))
            n = min(max(1, round(float(abs(gaps[i])))), self.max_steps[i])
            proposed, moved = current.copy(), 0
            while moved < n:
                value = feasible_step(key, direction, proposed, locked=ctx.locked, bounds=ctx.bounds)
                if value is None:
                    break
                proposed[i], moved = value, moved + 1
            if moved:
                rec = step_recommendation(ctx, key, direction, strategy=self.name)
                return replace(rec, proposed=proposed)
        return step_recommendation(ctx, None, 0, fallbacks=[(SETTING_KEYS[i], int(np.sign(gaps[i])))
                                                            for i in order], strategy=self.name)
