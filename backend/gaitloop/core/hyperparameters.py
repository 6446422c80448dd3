"""The method's hyperparameters (paper eqs. 5–7): rating scale, L1 weights, gain and stop."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pydantic import ConfigDict, StrictInt

from .stored import STORED_CONFIG, Number, StoredForm

__all__ = ["STORED_HYPERPARAMETERS", "Hyperparameters"]


@dataclass(frozen=True)
class Hyperparameters:
    """Hyperparameters of the method.

    The defaults were re-checked on the simulated 16-subject study with subject-held-out folds
    and closed-loop trials on unseen virtual subjects (docs/method.md §7): S = 3, because with S = 2 the HS and TO reward models collapse to
    constants on held-out subjects and the closed loop reaches the target less often (31 % vs
    51 % of 100 trials); λ1 = λ2 = 1, λ3 = 10, α = 1, β = 0.03 kept (no candidate was better
    beyond noise; larger λ3 only scores higher by turning the law into mean reversion).

    Attributes:
        levels: S, 3 (ratings 1..3) or 2 (binary, as the paper's closed loop).
        l1_quadratic: λ1 of eq. (5) (elementwise L1 on W).
        l1_linear: λ2 of eq. (5) (L1 on w).
        l1_steady: λ3 of eq. (7) (L1 on M).
        alpha: gain α of eq. (6) (scaled-feature units per reward unit).
        beta: stopping threshold β on max |Δs̃| (fraction of a setting's range).
        eps: W ⪯ −εI margin.
    """

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    levels: StrictInt = 3
    l1_quadratic: Number = 1.0
    l1_linear: Number = 1.0
    l1_steady: Number = 10.0
    alpha: Number = 1.0
    beta: Number = 0.03
    eps: Number = 1e-6

    def __post_init__(self) -> None:
        if self.levels not in (2, 3):
            raise ValueError(f"levels must be 2 or 3, got {self.levels!r}")
        for name in ("l1_quadratic", "l1_linear", "l1_steady", "beta"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number ≥ 0, got {v!r}")
        for name in ("alpha", "eps"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        """The stored form (``models.hyperparameters``, and ``hyper`` of a stored model): the
        fields by name."""
        return STORED_HYPERPARAMETERS.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Hyperparameters:
        """Read the stored form: missing keys take the defaults, unknown keys are refused
        (:class:`~.stored.StoredFormatError`)."""
        return STORED_HYPERPARAMETERS.load(d)


STORED_HYPERPARAMETERS: StoredForm[Hyperparameters] = StoredForm(Hyperparameters,
                                                                 "hyperparameters")
