"""An estimate of a subject's own physiological settings (its IPG) from one measurement.

The data-collection study records every subject's initial physiological gait settings (the IPG,
Table VIII set 1 — the settings the therapists found physiological before the perturbations),
so a model can learn where a subject's IPG lies from what a walk at some settings looks like::

    p̃ ≈ m + Bᵀ z,   z = ([x, s̃] − μ) / σ                                   (7,)

with x the 48 stacked scaled features, s̃ the normalised settings walked, p̃ the subject's
normalised IPG, ridge penalty ``l2`` (relative to N, on standardised columns), fitted on one row
per condition of all training subjects. Settings enter as regressors because with 100 % guidance
the angle features follow the settings: the deviation from the IPG shows in torques and timing,
and the IPG is "settings minus that deviation". In a trial every visit gives an estimate; the
strategy pools them (:func:`~gaitloop.core.forward.moves.pooled_ipg`), which averages the per-walk noise.

Leave-one-subject-out on the simulated 16-subject study (docs/recommender.md): mean |p̃̂ − p̃|
pooled over a subject's conditions is below one grid step for every setting, and 2–5× below the
population mean's error for speed and orthosis speed.

Subject covariates: height and mass are recorded for every subject and set part of the
IPG (stride length scales with height, BWS with mass). When the training data carry them,
:func:`fit_ipg` also fits the same ridge with the two as more regressors,
z = [x48, s̃, height (m), mass (kg)] (57,), and stores it as the estimator's ``body`` companion;
:meth:`IpgModel.predict` uses it when given the subject's (height, mass) and otherwise falls back
to the estimator **without** covariates (fitted on the same rows) — not to population means of
height and mass, which would leave the other coefficients fitted jointly with covariates that
are then missing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import ConfigDict

from ..stored import OMIT_NONE, STORED_CONFIG, FloatMatrix, FloatVector, StoredForm

__all__ = ["STORED_IPG", "IpgModel", "fit_ipg"]


@dataclass(frozen=True)
class IpgModel:
    """p̃ ≈ m + Bᵀ ((z − μ)/σ) with z = [x48, s̃] (55,); the ``body`` companion (or None) is the
    same with z = [x48, s̃, height_m, mass_kg] (57,)."""

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    mu: FloatVector  # (55,) — (57,) for a body companion
    sd: FloatVector  # (55,)
    m: FloatVector  # (7,)
    B: FloatMatrix  # (55, 7)
    l2: float = 1.0
    # fitted with height and mass as two more regressors; not stored when None
    body: Annotated[IpgModel | None, OMIT_NONE] = None

    def predict(self, x48: np.ndarray, s_norm: np.ndarray,
                body: tuple[float, float] | None = None) -> np.ndarray:
        """Normalised IPG estimate (7,), clipped to [0, 1], from one measurement; with ``body``
        = (height m, mass kg) and a fitted companion, the estimate with the covariates, else
        the one without them."""
        if body is not None and self.body is not None:
            return self.body._apply(x48, s_norm, np.asarray(body, float).reshape(2))
        return self._apply(x48, s_norm, np.zeros(0))

    def _apply(self, x48: np.ndarray, s_norm: np.ndarray, extra: np.ndarray) -> np.ndarray:
        z = np.concatenate([np.asarray(x48, float).reshape(-1), np.asarray(s_norm, float), extra])
        return np.clip(self.m + ((z - self.mu) / self.sd) @ self.B, 0.0, 1.0)

    def to_dict(self) -> dict[str, Any]:
        """The stored form: {"mu", "sd", "m", "B", "l2"} and "body" when there is one."""
        return STORED_IPG.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> IpgModel:
        """Read the stored form; unknown keys are refused."""
        return STORED_IPG.load(d)


STORED_IPG: StoredForm[IpgModel] = StoredForm(IpgModel, "IPG estimator")


def fit_ipg(X48: np.ndarray, s_norm: np.ndarray, p_norm: np.ndarray, *, l2: float = 1.0,
            body: np.ndarray | None = None) -> IpgModel:
    """Ridge fit. X48: (N, 48) scaled features; s_norm, p_norm: (N, 7) normalised settings walked
    and the subject's normalised IPG of each row; body: (N, 2) the row's subject's [height m,
    mass kg] — when given, the companion with them as regressors is fitted too."""
    Z = np.hstack([np.asarray(X48, float).reshape(len(s_norm), -1), np.asarray(s_norm, float)])
    base = _ridge(Z, np.asarray(p_norm, float), l2)
    if body is None:
        return base
    Zb = np.hstack([Z, np.asarray(body, float).reshape(len(Z), 2)])
    return replace(base, body=_ridge(Zb, np.asarray(p_norm, float), l2))


def _ridge(Z: np.ndarray, P: np.ndarray, l2: float) -> IpgModel:
    mu, sd = Z.mean(axis=0), Z.std(axis=0)
    sd[sd < 1e-12] = 1.0
    Zs = (Z - mu) / sd
    m = P.mean(axis=0)
    A = Zs.T @ Zs + l2 * Z.shape[0] * 1e-2 * np.eye(Zs.shape[1])
    B = np.linalg.solve(A, Zs.T @ (P - m))
    return IpgModel(mu, sd, m, B, float(l2))
