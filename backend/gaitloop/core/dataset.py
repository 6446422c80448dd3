"""The training data of the method (paper eq. 2), one row per rating sample.

A condition (one recording at one settings vector) rated by two raters gives two rows with the
same features and settings and the same ``condition`` id. Splits for cross-validation are made
by condition so that the two ratings of a condition never end up on both sides.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .features import N_FEATURES
from .phases import PHASES
from .settings import N_SETTINGS, SETTING_KEYS, SETTINGS

__all__ = ["Dataset", "DatasetError"]

_N_PHASES = len(PHASES)


class DatasetError(ValueError):
    """A training data set with inconsistent shapes or values; the message names the field."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


@dataclass
class Dataset:
    """Rating samples {x_i, s_i, r_i}.

    Attributes:
        features: (N, 4, 12) raw (unscaled) features, PHASES × FEATURE_NAMES, mean of legs.
        settings: (N, 7) physical settings, SETTINGS order.
        ratings: (N, 4) integer ratings 1..3 per phase (PHASES order).
        subject: (N,) subject codes (str).
        condition: (N,) condition ids (str or int); rows of one condition share features.
        rater: (N,) rater names (str).
        physiological: subject code → (7,) physical settings s^ex (the IPG, Table V); every
            subject in ``subject`` must have one.
        anthropometrics: subject code → (2,) [height (m), body mass (kg)], what a clinic
            records (optional; regressors of the forward strategy's IPG estimator); empty by
            default, so data without it loads unchanged, and subjects may be missing
            (:meth:`anthropometrics_of_rows` is then None).
    """

    features: np.ndarray
    settings: np.ndarray
    ratings: np.ndarray
    subject: np.ndarray
    condition: np.ndarray
    rater: np.ndarray
    physiological: Mapping[str, np.ndarray] = field(default_factory=dict)
    anthropometrics: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.features = np.asarray(self.features, dtype=float)
        self.settings = np.asarray(self.settings, dtype=float)
        r = np.asarray(self.ratings)
        self.subject = np.asarray(self.subject).astype(str)
        self.condition = np.asarray(self.condition)
        self.rater = np.asarray(self.rater).astype(str)
        n = self.features.shape[0] if self.features.ndim >= 1 else -1
        if self.features.shape != (n, _N_PHASES, N_FEATURES):
            raise DatasetError(
                f"features must have shape (N, {_N_PHASES}, {N_FEATURES}), got {self.features.shape}",
                "features",
            )
        if n == 0:
            raise DatasetError("the data set is empty", "features")
        for name, arr, shape in (
            ("settings", self.settings, (n, N_SETTINGS)),
            ("ratings", r, (n, _N_PHASES)),
            ("subject", self.subject, (n,)),
            ("condition", self.condition, (n,)),
            ("rater", self.rater, (n,)),
        ):
            if arr.shape != shape:
                raise DatasetError(f"{name} must have shape {shape}, got {arr.shape}", name)
        if not np.all(np.isfinite(self.features)):
            i = int(np.flatnonzero(~np.isfinite(self.features).all(axis=(1, 2)))[0])
            raise DatasetError(f"features of row {i} contain NaN or inf", "features")
        if not np.all(np.isfinite(self.settings)):
            raise DatasetError("settings contain NaN or inf", "settings")
        rf = r.astype(float)
        bad = ~np.isfinite(rf) | (rf != np.round(rf)) | (rf < 1) | (rf > 3)
        if bad.any():
            i, j = map(int, np.argwhere(bad)[0])
            raise DatasetError(
                f"ratings must be integers 1..3; row {i}, phase {PHASES[j].value} is {r[i, j]!r}",
                "ratings",
            )
        self.ratings = rf.astype(np.int64)
        lo = np.array([s.lo for s in SETTINGS])
        hi = np.array([s.hi for s in SETTINGS])
        out = (self.settings < lo - 1e-9) | (self.settings > hi + 1e-9)
        if out.any():
            i, k = map(int, np.argwhere(out)[0])
            raise DatasetError(
                f"settings row {i}: {SETTING_KEYS[k]} = {self.settings[i, k]:g} is outside the "
                f"device range {lo[k]:g}–{hi[k]:g}",
                "settings",
            )
        phys: dict[str, np.ndarray] = {}
        for code, values in dict(self.physiological).items():
            v = np.asarray(values, dtype=float).reshape(-1)
            if v.shape != (N_SETTINGS,) or not np.all(np.isfinite(v)):
                raise DatasetError(
                    f"physiological settings of subject {code!r} must be 7 finite values",
                    "physiological",
                )
            phys[str(code)] = v
        missing = sorted(set(self.subject) - set(phys))
        if missing:
            raise DatasetError(
                f"no physiological settings for subject(s): {', '.join(missing)}", "physiological"
            )
        self.physiological = phys
        body: dict[str, np.ndarray] = {}
        for code, values in dict(self.anthropometrics).items():
            v = np.asarray(values, dtype=float).reshape(-1)
            if v.shape != (2,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise DatasetError(
                    f"anthropometrics of subject {code!r} must be 2 positive values "
                    "(height in m, mass in kg)", "anthropometrics",
                )
            body[str(code)] = v
        self.anthropometrics = body

    def __len__(self) -> int:
        return int(self.features.shape[0])

    def stacked(self) -> np.ndarray:
        """Features as (N, 48), stacked [x_HS, x_MS, x_TO, x_MSW]."""
        return self.features.reshape(len(self), -1)

    def subjects(self) -> list[str]:
        """Distinct subject codes in order of first appearance."""
        seen: dict[str, None] = {}
        for s in self.subject:
            seen.setdefault(str(s), None)
        return list(seen)

    def subset(self, mask_or_idx: np.ndarray | Sequence[int] | Sequence[bool]) -> Dataset:
        """Rows selected by a boolean mask (N,) or an index array; physiological of the kept
        subjects only."""
        sel = np.asarray(mask_or_idx)
        if sel.dtype == bool:
            if sel.shape != (len(self),):
                raise DatasetError(f"mask must have shape ({len(self)},), got {sel.shape}", "mask")
            sel = np.flatnonzero(sel)
        sel = sel.astype(np.int64)
        keep = set(self.subject[sel])
        return Dataset(
            features=self.features[sel],
            settings=self.settings[sel],
            ratings=self.ratings[sel],
            subject=self.subject[sel],
            condition=self.condition[sel],
            rater=self.rater[sel],
            physiological={k: v for k, v in self.physiological.items() if k in keep},
            anthropometrics={k: v for k, v in self.anthropometrics.items() if k in keep},
        )

    def condition_keys(self) -> np.ndarray:
        """(N,) str key identifying a condition across subjects: ``"<subject>|<condition>"``."""
        return np.char.add(np.char.add(self.subject, "|"), self.condition.astype(str))

    def physiological_of_rows(self) -> np.ndarray:
        """(N, 7) each row's subject's physiological settings s^ex (physical)."""
        return np.stack([self.physiological[s] for s in self.subject])

    def anthropometrics_of_rows(self) -> np.ndarray | None:
        """(N, 2) each row's subject's [height (m), mass (kg)], or None unless every subject in
        the data set has them."""
        if not set(self.subject) <= set(self.anthropometrics):
            return None
        return np.stack([self.anthropometrics[s] for s in self.subject])
