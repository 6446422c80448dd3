"""The forward model of the forward strategy: scaled features from settings, per subject.

Per phase, fitted on the data-collection study (one row per condition)::

    x_i = a_subject(i) + J0 (s̃_i − s̃_ref) + Q (s̃_i − s̃_ref)²        (48 stacked scaled features)

with subject fixed effects a (removed by within-subject centring: the subject's own gait is unknown
at test time and comes from the anchoring measurement), a linear term J0 (48 × 7) and a
per-setting quadratic term Q (48 × 7); Table VIII varies settings one (or two) at a time, so cross
terms are not identifiable and are not fitted. Ridge penalty ``l2`` on standardised columns.
J(s̃) = J0 + 2 Q diag(s̃ − s̃_ref) = ∂x/∂s̃ (the paper's Remark 1 allows any steady-state model).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pydantic import ConfigDict

from ..settings import N_SETTINGS
from ..stored import STORED_CONFIG, FloatMatrix, FloatVector, StoredForm

__all__ = ["STORED_FORWARD_MODEL", "ForwardModel", "fit_forward"]


@dataclass(frozen=True)
class ForwardModel:
    """x ≈ a_subject + J0 (s̃ − ref) + Q (s̃ − ref)² on stacked scaled features (48)."""

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    ref: FloatVector  # (7,) normalised reference settings
    J0: FloatMatrix  # (48, 7)
    Q: FloatMatrix  # (48, 7)
    l2: float = 1.0
    r2: float | None = None  # within-subject R² on the training data (diagnostic)

    def f(self, s_norm: np.ndarray) -> np.ndarray:
        """Model features without the subject term: (7,) → (48,), or (n, 7) → (n, 48)."""
        d = np.asarray(s_norm, dtype=float) - self.ref
        return d @ self.J0.T + (d * d) @ self.Q.T

    def jacobian(self, s_norm: np.ndarray) -> np.ndarray:
        """∂x/∂s̃ at s̃: (48, 7)."""
        d = np.asarray(s_norm, dtype=float) - self.ref
        return self.J0 + 2.0 * self.Q * d[None, :]

    def predict_from(self, x_now: np.ndarray, s_now: np.ndarray, s_new: np.ndarray) -> np.ndarray:
        """Anchored prediction: x_now (48,) + f(s_new) − f(s_now)."""
        return np.asarray(x_now).reshape(-1) + self.f(s_new) - self.f(s_now)

    def to_dict(self) -> dict[str, Any]:
        """The stored form: {"ref", "J0", "Q", "l2", "r2"}."""
        return STORED_FORWARD_MODEL.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ForwardModel:
        """Read the stored form; unknown keys are refused."""
        return STORED_FORWARD_MODEL.load(d)


STORED_FORWARD_MODEL: StoredForm[ForwardModel] = StoredForm(ForwardModel, "forward model")


def _ridge_within(
    Z: np.ndarray, X: np.ndarray, subject: Sequence[str] | np.ndarray, l2: float
) -> tuple[np.ndarray, float]:
    """Ridge regression of X (N, q) on Z (N, p) with subject fixed effects (within-subject
    centring of both); penalty ``l2`` × N × 1e-2 on the standardised centred design.

    Returns:
        (B (p, q) coefficients on the unstandardised design, within-subject R² of the fit).
    """
    subj = np.asarray(subject)
    Zc, Xc = np.array(Z, dtype=float), np.array(X, dtype=float)
    for code in np.unique(subj):
        m = subj == code
        Zc[m] -= Zc[m].mean(axis=0)
        Xc[m] -= Xc[m].mean(axis=0)
    sd = Zc.std(axis=0)
    sd[sd < 1e-12] = 1.0
    Zs = Zc / sd
    gram = Zs.T @ Zs + np.diag(np.full(Z.shape[1], float(l2)) * Zs.shape[0] * 1e-2)
    B = np.linalg.solve(gram, Zs.T @ Xc) / sd[:, None]
    resid = Xc - Zc @ B
    return B, float(1.0 - (resid**2).sum() / max((Xc**2).sum(), 1e-12))


def fit_forward(
    X: np.ndarray, s_norm: np.ndarray, subject: Sequence[str] | np.ndarray, *, l2: float = 1.0
) -> ForwardModel:
    """Ridge fit of the forward model with subject fixed effects.

    Args:
        X: (N, 48) stacked scaled features, one row per condition.
        s_norm: (N, 7) normalised settings.
        subject: (N,) subject codes (the fixed effects).
        l2: ridge penalty on standardised design columns (relative to N).
    """
    X = np.asarray(X, dtype=float).reshape(len(s_norm), -1)
    S = np.asarray(s_norm, dtype=float)
    ref = S.mean(axis=0)
    D = S - ref
    B, r2 = _ridge_within(np.hstack([D, D * D]), X, subject, l2)  # B: (14, 48)
    return ForwardModel(ref, B[:N_SETTINGS].T.copy(), B[N_SETTINGS:].T.copy(), float(l2), r2)
