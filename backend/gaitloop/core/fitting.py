"""Fitting the reward models on a data set: compiled eq. (5) problems cached by rating scale,
the four per-phase fits, and the one-row-per-condition index of steady-state data.

Shared by the paper's model (:mod:`gaitloop.core.model`), cross-validation and the forward
strategy's ensemble (:mod:`gaitloop.core.forward`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .dataset import Dataset
from .hyperparameters import Hyperparameters
from .phases import PHASES
from .reward import RewardFitter, RewardModel

__all__ = ["Progress", "fit_rewards", "fitter_for", "unique_conditions"]

Progress = Callable[[float, str], None]


def unique_conditions(dataset: Dataset) -> np.ndarray:
    """Indices of the first row of each condition (steady-state data: one row per recording)."""
    _, first = np.unique(dataset.condition_keys(), return_index=True)
    return np.sort(first)


def fitter_for(
    cache: dict[int, RewardFitter], levels: int, n_features: int, n_rows: int, eps: float
) -> RewardFitter:
    """A compiled reward problem for S = ``levels`` with room for ``n_rows`` (cached by S)."""
    f = cache.get(levels)
    if f is None or f.capacity < n_rows or f.eps != eps or f.n_features != n_features:
        f = cache[levels] = RewardFitter(n_features, levels, n_rows, eps=eps)
    return f


def fit_rewards(
    X: np.ndarray,
    ratings: np.ndarray,
    hyper: Hyperparameters,
    fitter: RewardFitter,
    progress: Progress | None = None,
) -> tuple[RewardModel, ...]:
    """The 4 reward models (PHASES order) for scaled X (N, 4, 12) and raw ratings (N, 4)."""
    out = []
    for j, phase in enumerate(PHASES):
        if progress:
            progress(j / 5, f"fitting the {phase.value} reward model")
        out.append(
            fitter.fit(
                X[:, j], ratings[:, j], l1_quadratic=hyper.l1_quadratic, l1_linear=hyper.l1_linear
            )
        )
    return tuple(out)


