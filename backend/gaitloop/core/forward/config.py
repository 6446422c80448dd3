"""The forward strategy's configuration: the shipped values, validated when constructed.

Units: rewards on the reward models' rating scale (1..S); ``max_steps``/``min_steps`` in device
grid steps per setting (SETTINGS order); ``target_tol`` and ``posterior_sd`` in grid steps.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pydantic import ConfigDict, StrictInt

from ..settings import N_SETTINGS
from ..stored import STORED_CONFIG, Number, StoredForm

__all__ = ["STORED_FORWARD_CONFIG", "ForwardConfig"]


@dataclass(frozen=True)
class ForwardConfig:
    """Choices of the forward strategy (:mod:`gaitloop.core.forward.recommender`).

    Attributes:
        margin: without the current walk's ratings, stop ("converged") when every phase's
            predicted reward is ≥ r* + margin (r* the rating-3 boundary of the reward scale).
        min_gain: without the current walk's ratings, the utility gain a step needs (> it).
        min_gain_rated: the same while the ratings say "not yet" (−1: the best unvisited step is
            taken, a ratings-guided local search).
        cap: a phase earns nothing above r* + cap (or its own corrected reward + cap).
        step_cost: subtracted from the gain per grid step beyond the first.
        max_steps: most grid steps one adaptation moves a setting (7,), BWS 3 × 5 kg.
        min_steps: fewest grid steps (7,); BWS at least 10 kg or not at all.
        unsure_below: ensemble agreement below which a step is flagged ``unsure``.
        l2: ridge penalty of the forward model (training).
        ipg_l2: ridge penalty of the IPG estimator (training).
        offset_prior: shrinkage of the per-phase reward offset (pseudo-visits of zero residual).
        keep_weight: penalty per unit of predicted reward drop of a phase rated 3.
        target_tol: a setting more than this many grid steps from the IPG estimate is stepped
            towards it before the reward utility decides.
        ipg_pool: the IPG estimate averages the estimates of the trial's last ``ipg_pool``
            visits (0: all of them).
        posterior_sd: prior sd (grid steps) of the IPG posterior given the trial's ratings.
        patience: stop ("no_improvement") once this many rated walks in a row have not raised
            the ratings sum above its best so far in the trial; None: never. 12 ships: a live
            trial has no cap on adaptations, so without this stop a trial that does not reach
            a physiological gait never stops. On the training subjects' development folds
            (``gaitloop simulate tune --data STUDY --grid patience=none,3,4,5,6,8,10,12
            --subjects 16`` on the 40-subject multi_deviation study of docs/recommender.md)
            k = 3…6 reached 68–81 % of 160 trials, k = 12 88.8 %, no stop 91.2 %; of the
            values with a stop, 12 reached most.
    """

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    margin: Number = 0.1
    min_gain: Number = 0.05
    min_gain_rated: Number = -1.0
    cap: Number = 0.25
    step_cost: Number = 0.02
    max_steps: tuple[StrictInt, ...] = (2, 2, 2, 2, 2, 2, 3)
    min_steps: tuple[StrictInt, ...] = (1, 1, 1, 1, 1, 1, 2)
    unsure_below: Number = 0.6
    l2: Number = 1.0
    ipg_l2: Number = 1.0
    offset_prior: Number = 2.0
    keep_weight: Number = 1.0
    target_tol: Number = 0.5
    ipg_pool: StrictInt = 2
    posterior_sd: Number = 0.5
    patience: StrictInt | None = 12

    def __post_init__(self) -> None:
        for name in ("margin", "min_gain", "min_gain_rated"):
            _number(name, getattr(self, name))
        for name in ("cap", "step_cost", "offset_prior", "keep_weight", "target_tol"):
            if _number(name, getattr(self, name)) < 0:
                raise ValueError(f"ForwardConfig.{name} must be ≥ 0, got {getattr(self, name)!r}")
        for name in ("l2", "ipg_l2", "posterior_sd"):
            if not _number(name, getattr(self, name)) > 0:
                raise ValueError(f"ForwardConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0.0 <= _number("unsure_below", self.unsure_below) <= 1.0:
            raise ValueError(f"ForwardConfig.unsure_below must be in [0, 1], got {self.unsure_below!r}")
        lo = _steps("min_steps", self.min_steps)
        hi = _steps("max_steps", self.max_steps)
        if any(a > b for a, b in zip(lo, hi, strict=True)):
            raise ValueError("ForwardConfig.min_steps must not exceed max_steps for any setting")
        if _integer("ipg_pool", self.ipg_pool) < 0:
            raise ValueError(f"ForwardConfig.ipg_pool must be ≥ 0, got {self.ipg_pool!r}")
        if self.patience is not None and _integer("patience", self.patience) < 1:
            raise ValueError(f"ForwardConfig.patience must be ≥ 1 or None, got {self.patience!r}")

    def to_dict(self) -> dict[str, Any]:
        """The stored form: the fields by name (``max_steps``/``min_steps`` as lists)."""
        return STORED_FORWARD_CONFIG.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ForwardConfig:
        """The stored configuration; unknown keys are refused, missing ones take the defaults."""
        return STORED_FORWARD_CONFIG.load(d)


def _number(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise ValueError(f"ForwardConfig.{name} must be a finite number, got {v!r}")
    return float(v)


def _integer(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise ValueError(f"ForwardConfig.{name} must be an integer, got {v!r}")  # noqa: TRY004
    return int(v)


def _steps(name: str, v: Any) -> tuple[int, ...]:
    if not isinstance(v, tuple) or len(v) != N_SETTINGS:
        raise ValueError(f"ForwardConfig.{name} must be a tuple of {N_SETTINGS} integers, got {v!r}")
    out = tuple(_integer(name, n) for n in v)
    if min(out) < 1:
        raise ValueError(f"ForwardConfig.{name} must be ≥ 1 grid step for every setting, got {v!r}")
    return out


STORED_FORWARD_CONFIG: StoredForm[ForwardConfig] = StoredForm(ForwardConfig,
                                                              "forward configuration")
