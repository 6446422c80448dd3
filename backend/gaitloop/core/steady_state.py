"""The steady-state model s̃ ≈ M x + c (paper eq. 7; docs/method.md, section 5).

    minimise_{M, c}  Σ_i ‖s̃_i − M x_i − c‖²₂ + λ3 ‖M‖₁

over the stacked, scaled 48-vectors x_i = [x_HS, x_MS, x_TO, x_MSW] and normalised settings
s̃_i ∈ [0, 1]⁷. The intercept c is our addition (the paper has s ≈ Mx): s̃ is not zero-mean, so
without c the lasso would have to spend ‖M‖₁ on reproducing the mean. c is not penalised; it
is eliminated exactly by centring (c = mean(s̃) − M mean(x)), and M solves the centred lasso. This is the same
problem as scikit-learn's ``Lasso(alpha=λ3 / (2N), fit_intercept=True)``.

Solver: the seven problems are solved together as one QP by Clarabel (interior point, fast on
the nearly collinear features, where plain coordinate descent needs thousands of sweeps), then
polished by at most ``max_sweeps`` coordinate-descent sweeps, which restores exact zeros.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import clarabel
import numpy as np
import scipy.sparse as sp
from pydantic import ConfigDict

from .stored import STORED_CONFIG, FloatMatrix, FloatVector, Int, StoredForm

__all__ = ["STORED_STEADY_STATE", "SteadyStateFitError", "SteadyStateModel", "fit_steady_state"]


class SteadyStateFitError(ValueError):
    """Bad training data for the steady-state model."""


@dataclass(frozen=True)
class SteadyStateModel:
    """s̃ ≈ M x + c.

    Attributes:
        M: (7, 48) in SETTINGS × (PHASES-stacked features) order.
        intercept: c, (7,).
        l1: λ3 used.
        iterations: coordinate-descent sweeps.
    """

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    M: FloatMatrix
    intercept: FloatVector
    l1: float = 0.0
    iterations: Int = 0

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Normalised settings for stacked scaled features: (48,) → (7,), (N, 48) → (N, 7).

        (4, 12) or (N, 4, 12) inputs are stacked in PHASES order first.
        """
        X = np.asarray(X, dtype=float)
        if X.shape[-2:] == (4, 12) and X.ndim in (2, 3):
            X = X.reshape(X.shape[:-2] + (48,))
        return X @ self.M.T + self.intercept

    def to_dict(self) -> dict[str, Any]:
        """The stored form: {"M", "intercept", "l1", "iterations"}."""
        return STORED_STEADY_STATE.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SteadyStateModel:
        """Read the stored form; unknown keys are refused (:class:`~.stored.StoredFormatError`)."""
        return STORED_STEADY_STATE.load(d)


STORED_STEADY_STATE: StoredForm[SteadyStateModel] = StoredForm(SteadyStateModel,
                                                               "steady-state model")


def fit_steady_state(
    X: np.ndarray,
    settings_norm: np.ndarray,
    *,
    l1: float,
    tol: float = 1e-10,
    max_sweeps: int = 20,
) -> SteadyStateModel:
    """Fit eq. (7) with an unpenalised intercept.

    Args:
        X: stacked scaled features, (N, p) (p = 48 for the method) or (N, 4, 12).
        settings_norm: normalised settings s̃, (N, m) (m = 7).
        l1: λ3 ≥ 0.
        tol: stop when no coefficient changes by more than ``tol`` (relative to the data scale).
        max_sweeps: safety cap on coordinate-descent sweeps.

    Raises:
        SteadyStateFitError: shape mismatch, NaN/inf, fewer than 2 samples, negative λ3.
    """
    X = np.asarray(X, dtype=float)
    if X.ndim == 3:
        X = X.reshape(X.shape[0], -1)
    S = np.asarray(settings_norm, dtype=float)
    if X.ndim != 2 or S.ndim != 2 or X.shape[0] != S.shape[0]:
        raise SteadyStateFitError(
            f"shape mismatch: features {X.shape}, settings {S.shape}; need (N, p) and (N, m)"
        )
    if X.shape[0] < 2:
        raise SteadyStateFitError(f"need at least 2 samples, got {X.shape[0]}")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(S))):
        raise SteadyStateFitError("features or settings contain NaN or inf")
    if not (np.isfinite(l1) and l1 >= 0):
        raise SteadyStateFitError(f"l1 must be a finite number ≥ 0, got {l1!r}")
    x_mean, s_mean = X.mean(axis=0), S.mean(axis=0)
    Xc, Sc = X - x_mean, S - s_mean
    G = Xc.T @ Xc  # (p, p)
    C = Xc.T @ Sc  # (p, m)
    B = _interior_point(G, C, l1) if l1 > 0 else np.linalg.lstsq(Xc, Sc, rcond=None)[0]
    B, sweeps = _coordinate_descent(G, C, l1, B, tol, max_sweeps)
    M = B.T.copy()
    return SteadyStateModel(M=M, intercept=s_mean - M @ x_mean, l1=float(l1), iterations=sweeps)


def _interior_point(G: np.ndarray, C: np.ndarray, l1: float) -> np.ndarray:
    """All m lasso problems at once as one QP for Clarabel: min Σ_k b_kᵀGb_k − 2C_kᵀb_k + λ3 Σ t,
    t ≥ ±b. Returns B (p, m) to solver accuracy; :func:`_coordinate_descent` then polishes it
    (exact zeros, tight optimality)."""
    p, m = C.shape
    nb = p * m
    Gu = sp.triu(sp.csc_matrix(2.0 * G))
    P = sp.block_diag([Gu] * m + [sp.csc_matrix((nb, nb))], format="csc")
    q = np.concatenate([-2.0 * C.T.reshape(-1), np.full(nb, float(l1))])
    eye = sp.identity(nb, format="csc")
    A = sp.vstack([sp.hstack([eye, -eye]), sp.hstack([-eye, -eye])], format="csc")
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.direct_solve_method = "qdldl"
    sol = clarabel.DefaultSolver(P, q, A, np.zeros(2 * nb), [clarabel.NonnegativeConeT(2 * nb)], settings).solve()
    if str(sol.status) not in ("Solved", "AlmostSolved"):
        raise SteadyStateFitError(f"steady-state QP did not solve (status: {sol.status})")
    return np.asarray(sol.x[:nb]).reshape(m, p).T.copy()


def _coordinate_descent(
    G: np.ndarray, C: np.ndarray, l1: float, B: np.ndarray, tol: float, max_sweeps: int
) -> tuple[np.ndarray, int]:
    """Cyclic coordinate descent on the Gram form from a start B (p, m); all m columns at once."""
    p = C.shape[0]
    B = B.copy()
    diag = np.diag(G).copy()
    active = np.flatnonzero(diag > 1e-12 * max(1.0, float(diag.max(initial=0.0))))
    B[np.setdiff1d(np.arange(p), active)] = 0.0
    half = 0.5 * l1
    scale = max(1.0, float(np.abs(C).max(initial=0.0)))
    GB = G @ B
    sweeps = 0
    for sweeps in range(1, max_sweeps + 1):
        biggest = 0.0
        for j in active:
            old = B[j].copy()
            rho = C[j] - GB[j] + diag[j] * old
            new = np.sign(rho) * np.maximum(np.abs(rho) - half, 0.0) / diag[j]
            d = new - old
            if np.any(d):
                B[j] = new
                GB += np.outer(G[:, j], d)
                biggest = max(biggest, float(np.abs(d).max() * diag[j]))
        if biggest <= tol * scale:
            break
    return B, sweeps
