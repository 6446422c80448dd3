"""Z-score scaling of features with the statistics of the training data (paper §III)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pydantic import ConfigDict

from .stored import STORED_CONFIG, FloatArray, StoredForm

__all__ = ["DEFAULT_STD_FLOOR", "STORED_SCALER", "Scaler"]

DEFAULT_STD_FLOOR = 1e-8


@dataclass(frozen=True)
class Scaler:
    """x_scaled = (x − mean) / std, feature-wise.

    Attributes:
        mean: feature means, any shape (e.g. (4, 12) or (48,)), in raw units.
        std: feature standard deviations (population, ddof = 0), same shape, floored at
            ``std_floor`` so constant features map to 0 instead of dividing by zero.
        std_floor: the floor used when fitting.
    """

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    mean: FloatArray
    std: FloatArray
    std_floor: float = DEFAULT_STD_FLOOR

    @classmethod
    def fit(cls, X: np.ndarray, std_floor: float = DEFAULT_STD_FLOOR) -> Scaler:
        """Fit on samples X of shape (N, ...) (statistics over axis 0)."""
        X = np.asarray(X, dtype=float)
        if X.ndim < 2 or X.shape[0] < 2:
            raise ValueError(f"Scaler.fit needs at least 2 samples of shape (N, ...), got {X.shape}")
        if not np.all(np.isfinite(X)):
            raise ValueError("Scaler.fit: features contain NaN or inf")
        if not std_floor > 0:
            raise ValueError(f"std_floor must be > 0, got {std_floor!r}")
        return cls(X.mean(axis=0), np.maximum(X.std(axis=0), std_floor), float(std_floor))

    def _check(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.shape[X.ndim - self.mean.ndim :] != self.mean.shape:
            raise ValueError(
                f"features of shape {X.shape} do not end in the scaler's shape {self.mean.shape}"
            )
        return X

    def transform(self, X: np.ndarray) -> np.ndarray:
        """Raw → scaled; X of shape (..., *mean.shape)."""
        return (self._check(X) - self.mean) / self.std

    def inverse(self, X_scaled: np.ndarray) -> np.ndarray:
        """Scaled → raw; inverse of :meth:`transform`."""
        return self._check(X_scaled) * self.std + self.mean

    def to_dict(self) -> dict[str, Any]:
        """The stored form: {"mean", "std", "std_floor"} (arrays as nested lists)."""
        return STORED_SCALER.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Scaler:
        """Read the stored form; unknown keys are refused (:class:`~.stored.StoredFormatError`)."""
        return STORED_SCALER.load(d)


STORED_SCALER: StoredForm[Scaler] = StoredForm(Scaler, "scaler")
