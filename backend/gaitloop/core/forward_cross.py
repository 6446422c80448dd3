"""A forward model with pairwise cross terms (issue 9, round 6b; docs/recommender-round-6b.md).

Per phase, fitted on the data-collection study (one row per condition)::

    x_i = a_subject(i) + J0 d_i + Q d_i² + C p(d_i),   d_i = s̃_i − s̃_ref            (48,)

with p(d) = (d_k d_l)_{k<l} the 21 pairwise products of the 7 normalised setting deviations (in
:data:`PAIRS` order), subject fixed effects a removed by within-subject centring (as in
:func:`gaitloop.core.forward_model.fit_forward`), J0 and Q (48 × 7) and C (48 × 21). Table VIII
moves one setting at a time in most sets, so C is not identifiable there (the ridge keeps it near
zero); the ``multi_deviation`` study moves 2–4 settings per set and identifies it. Ridge penalty
``l2`` on standardised columns (relative to N), ``l2_cross`` on the cross columns (default: the
same). The sensitivity at s̃ is

    J(s̃)[:, m] = J0[:, m] + 2 Q[:, m] d_m + Σ_{l≠m} C[:, (m, l)] d_l = ∂x/∂s̃_m.

:class:`ForwardCrossModel` has the interface of :class:`~gaitloop.core.forward_model.ForwardModel`
(``f``, ``jacobian``, ``predict_from``, ``to_dict``/``from_dict``, ``r2``, ``ref``, ``J0``, ``Q``,
``l2``), so the forward strategy can use it unchanged; :func:`forward_from_dict` reads either kind.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np

from .forward_model import ForwardModel, ridge_within
from .settings import N_SETTINGS

__all__ = ["PAIRS", "ForwardCrossModel", "fit_forward_cross", "forward_from_dict", "pair_products"]

PAIRS: tuple[tuple[int, int], ...] = tuple(combinations(range(N_SETTINGS), 2))  # 21 (k, l), k < l
_K = np.array([k for k, _ in PAIRS])
_L = np.array([m for _, m in PAIRS])


def pair_products(d: np.ndarray) -> np.ndarray:
    """p(d) = (d_k d_l)_{k<l}: (..., 7) → (..., 21) in :data:`PAIRS` order."""
    d = np.asarray(d, dtype=float)
    return d[..., _K] * d[..., _L]


@dataclass(frozen=True)
class ForwardCrossModel:
    """x ≈ a_subject + J0 d + Q d² + C p(d) with d = s̃ − ref, on stacked scaled features (48)."""

    ref: np.ndarray  # (7,) normalised reference settings
    J0: np.ndarray  # (48, 7)
    Q: np.ndarray  # (48, 7)
    C: np.ndarray  # (48, 21) in PAIRS order
    l2: float = 1.0
    l2_cross: float = 1.0
    r2: float | None = None  # within-subject R² on the training data (diagnostic)

    def f(self, s_norm: np.ndarray) -> np.ndarray:
        """Model features without the subject term: (7,) → (48,), or (n, 7) → (n, 48)."""
        d = np.asarray(s_norm, dtype=float) - self.ref
        return d @ self.J0.T + (d * d) @ self.Q.T + pair_products(d) @ self.C.T

    def jacobian(self, s_norm: np.ndarray) -> np.ndarray:
        """∂x/∂s̃ at s̃ (7,): (48, 7)."""
        d = np.asarray(s_norm, dtype=float).reshape(N_SETTINGS) - self.ref
        J = self.J0 + 2.0 * self.Q * d[None, :]
        # ∂(d_k d_l)/∂d_k = d_l and ∂/∂d_l = d_k
        np.add.at(J.T, _K, (self.C * d[_L][None, :]).T)
        np.add.at(J.T, _L, (self.C * d[_K][None, :]).T)
        return J

    def predict_from(self, x_now: np.ndarray, s_now: np.ndarray, s_new: np.ndarray) -> np.ndarray:
        """Anchored prediction: x_now (48,) + f(s_new) − f(s_now)."""
        return np.asarray(x_now).reshape(-1) + self.f(s_new) - self.f(s_now)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "cross", "ref": self.ref.tolist(), "J0": self.J0.tolist(),
                "Q": self.Q.tolist(), "C": self.C.tolist(), "l2": float(self.l2),
                "l2_cross": float(self.l2_cross), "r2": self.r2}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ForwardCrossModel:
        return cls(np.asarray(d["ref"], float), np.asarray(d["J0"], float),
                   np.asarray(d["Q"], float), np.asarray(d["C"], float), float(d.get("l2", 1.0)),
                   float(d.get("l2_cross", d.get("l2", 1.0))), d.get("r2"))


def forward_from_dict(d: Mapping[str, Any]) -> ForwardModel | ForwardCrossModel:
    """The stored forward model of either kind (``"kind": "cross"`` or none: quadratic)."""
    return ForwardCrossModel.from_dict(d) if d.get("kind") == "cross" else ForwardModel.from_dict(d)


def fit_forward_cross(
    X: np.ndarray, s_norm: np.ndarray, subject: Sequence[str], *, l2: float = 1.0,
    l2_cross: float | None = None,
) -> ForwardCrossModel:
    """Ridge fit of the cross-term forward model with subject fixed effects.

    Args:
        X: (N, 48) stacked scaled features, one row per condition.
        s_norm: (N, 7) normalised settings.
        subject: (N,) subject codes (the fixed effects).
        l2: ridge penalty on the standardised linear and square columns (relative to N, × 1e-2
            as in ``fit_forward``, so ``l2`` means the same in both).
        l2_cross: the same for the 21 cross columns (None: ``l2``).
    """
    X = np.asarray(X, dtype=float).reshape(len(s_norm), -1)
    S = np.asarray(s_norm, dtype=float)
    subj = np.asarray(subject)
    lc = float(l2 if l2_cross is None else l2_cross)
    ref = S.mean(axis=0)
    D = S - ref
    Z = np.hstack([D, D * D, pair_products(D)])
    pen = np.r_[np.full(2 * N_SETTINGS, float(l2)), np.full(len(PAIRS), lc)]
    B, r2 = ridge_within(Z, X, subj, pen)
    k = N_SETTINGS
    return ForwardCrossModel(ref, B[:k].T.copy(), B[k:2 * k].T.copy(), B[2 * k:].T.copy(),
                             float(l2), lc, r2)
