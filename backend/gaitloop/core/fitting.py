"""Fitting the reward models on a data set: reward fitters cached by rating scale, the merge of
identical rows into weighted ones, the four per-phase fits, and the one-row-per-condition index
of steady-state data.

Merging is exact: two samples with the same features and the same label on the model scale
have the same hinge terms in eq. (5), so they can be one row of weight 2 with the same optimum
(two raters who agree on a condition, or a subject drawn twice in a bootstrap resample).

Shared by the paper's model (:mod:`gaitloop.core.model`), cross-validation and the forward
strategy's ensemble (:mod:`gaitloop.core.forward`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from . import reward
from .dataset import Dataset
from .hyperparameters import Hyperparameters
from .phases import PHASES
from .reward import RewardFitter, RewardModel, map_ratings

__all__ = ["Progress", "fit_rewards", "fitter_for", "merge_rows", "unique_conditions"]

Progress = Callable[[float, str], None]


def unique_conditions(dataset: Dataset) -> np.ndarray:
    """Indices of the first row of each condition (steady-state data: one row per recording)."""
    _, first = np.unique(dataset.condition_keys(), return_index=True)
    return np.sort(first)


def merge_rows(
    X: np.ndarray, ratings: np.ndarray, levels: int, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Identical (feature row, label on the S = ``levels`` scale) pairs as one weighted row.

    Args:
        X: features (N, n) of one phase.
        ratings: raw ratings 1..3, shape (N,).
        levels: S (2 or 3); on S = 2, raw ratings 1 and 2 are one label and merge.
        weights: weight of each row (N,) (None: 1 each).

    Returns:
        (X (M, n), raw ratings (M,), weights (M,)) with M ≤ N: each distinct pair once, in
        order of first appearance, with a raw rating of the group and the summed weight.
    """
    X = np.asarray(X, dtype=float)
    r = np.asarray(ratings)
    c = np.ones(len(r)) if weights is None else np.asarray(weights, dtype=float)
    key = np.column_stack([X, map_ratings(r.astype(np.int64), levels)])
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    total = np.bincount(rank[inverse.reshape(-1)], weights=c, minlength=order.size)
    rows = first[order]
    return X[rows], r[rows], total


def fitter_for(
    cache: dict[int, RewardFitter], levels: int, n_features: int, n_rows: int, eps: float,
    solver: str | None = None,
) -> RewardFitter:
    """A reward fitter for S = ``levels`` with room for ``n_rows`` (cached by S; ``solver``
    None: ``reward.DEFAULT_SOLVER``)."""
    solver = reward.DEFAULT_SOLVER if solver is None else solver
    f = cache.get(levels)
    if (f is None or f.capacity < n_rows or f.eps != eps or f.n_features != n_features
            or f.solver != solver):
        f = cache[levels] = RewardFitter(n_features, levels, n_rows, eps=eps, solver=solver)
    return f


def fit_rewards(
    X: np.ndarray,
    ratings: np.ndarray,
    hyper: Hyperparameters,
    fitter: RewardFitter,
    progress: Progress | None = None,
    *,
    merge: bool = True,
) -> tuple[RewardModel, ...]:
    """The 4 reward models (PHASES order) for scaled X (N, 4, 12) and raw ratings (N, 4).

    ``merge``: fit on :func:`merge_rows` of each phase (same optimum, fewer rows); False fits
    every row with weight 1."""
    out = []
    for j, phase in enumerate(PHASES):
        if progress:
            progress(j / 5, f"fitting the {phase.value} reward model")
        if merge:
            Xj, rj, cj = merge_rows(X[:, j], ratings[:, j], fitter.levels)
        else:
            Xj, rj, cj = X[:, j], ratings[:, j], None
        out.append(
            fitter.fit(Xj, rj, l1_quadratic=hyper.l1_quadratic, l1_linear=hyper.l1_linear, weights=cj)
        )
    return tuple(out)


