"""An estimate of a subject's own physiological settings (its IPG) from one measurement (issue 9).

The data-collection study records every subject's initial physiological gait settings (the IPG,
Table VIII set 1 — the settings the therapists found physiological before the perturbations),
so a model can learn where a subject's IPG lies from what a walk at some settings looks like::

    p̃ ≈ m + Bᵀ z,   z = ([x, s̃] − μ) / σ                                   (7,)

with x the 48 stacked scaled features, s̃ the normalised settings walked, p̃ the subject's
normalised IPG, ridge penalty ``l2`` (relative to N, on standardised columns), fitted on one row
per condition of all training subjects. Settings enter as regressors because with 100 % guidance
the angle features follow the settings: the deviation from the IPG shows in torques and timing,
and the IPG is "settings minus that deviation". In a trial every visit gives an estimate; the
strategy pools them (``core.forward``), which averages the per-walk noise.

Leave-one-subject-out on the simulated 16-subject study (docs/recommender.md): mean |p̃̂ − p̃|
pooled over a subject's conditions is below one grid step for every setting, and 2–5× below the
population mean's error for speed and orthosis speed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["IpgModel", "fit_ipg"]


@dataclass(frozen=True)
class IpgModel:
    """p̃ ≈ m + Bᵀ ((z − μ)/σ) with z = [x48, s̃] (55,)."""

    mu: np.ndarray  # (55,)
    sd: np.ndarray  # (55,)
    m: np.ndarray  # (7,)
    B: np.ndarray  # (55, 7)
    l2: float = 1.0

    def predict(self, x48: np.ndarray, s_norm: np.ndarray) -> np.ndarray:
        """Normalised IPG estimate (7,), clipped to [0, 1], from one measurement."""
        z = np.concatenate([np.asarray(x48, float).reshape(-1), np.asarray(s_norm, float)])
        return np.clip(self.m + ((z - self.mu) / self.sd) @ self.B, 0.0, 1.0)

    def to_dict(self) -> dict[str, Any]:
        return {"mu": self.mu.tolist(), "sd": self.sd.tolist(), "m": self.m.tolist(),
                "B": self.B.tolist(), "l2": float(self.l2)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> IpgModel:
        return cls(np.asarray(d["mu"], float), np.asarray(d["sd"], float),
                   np.asarray(d["m"], float), np.asarray(d["B"], float), float(d.get("l2", 1.0)))


def fit_ipg(X48: np.ndarray, s_norm: np.ndarray, p_norm: np.ndarray, *, l2: float = 1.0) -> IpgModel:
    """Ridge fit. X48: (N, 48) scaled features; s_norm, p_norm: (N, 7) normalised settings walked
    and the subject's normalised IPG of each row."""
    Z = np.hstack([np.asarray(X48, float).reshape(len(s_norm), -1), np.asarray(s_norm, float)])
    P = np.asarray(p_norm, float)
    mu, sd = Z.mean(axis=0), Z.std(axis=0)
    sd[sd < 1e-12] = 1.0
    Zs = (Z - mu) / sd
    m = P.mean(axis=0)
    A = Zs.T @ Zs + l2 * Z.shape[0] * 1e-2 * np.eye(Zs.shape[1])
    B = np.linalg.solve(A, Zs.T @ (P - m))
    return IpgModel(mu, sd, m, B, float(l2))
