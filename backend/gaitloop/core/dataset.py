"""The training data of the method (paper eq. 2), one row per rating sample.

A condition (one recording at one settings vector) rated by two raters gives two rows with the
same features and settings and the same ``condition`` id. Splits for cross-validation are made
by condition so that the two ratings of a condition never end up on both sides.

Builders for data collected elsewhere (docs/library.md): :meth:`Dataset.from_arrays` and
:meth:`Dataset.from_frame`, whose one-row-per-rating-sample layout is :data:`FRAME_COLUMNS`
(features named ``<phase>.<feature>``, e.g. ``HS.hip_power_mean``) with the subjects' data in
:data:`SUBJECT_FRAME_COLUMNS` (the tidy study format's ``subjects.csv`` names).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .features import FEATURE_NAMES, N_FEATURES
from .phases import PHASE_CODES, PHASES
from .settings import FIXED_SETTINGS, N_SETTINGS, SETTING_KEYS, SETTINGS

__all__ = ["FRAME_COLUMNS", "FRAME_FEATURE_COLUMNS", "FRAME_ID_COLUMNS", "FRAME_RATING_COLUMNS",
           "SUBJECT_FRAME_COLUMNS", "Dataset", "DatasetError"]

_N_PHASES = len(PHASES)

FRAME_ID_COLUMNS: tuple[str, ...] = ("subject", "condition", "rater")
"""Identifier columns of :meth:`Dataset.from_frame`'s rows frame."""
FRAME_RATING_COLUMNS: tuple[str, ...] = PHASE_CODES
"""One rating column per phase, named by its code (HS, MS, TO, MSW): integers 1..3."""
FRAME_FEATURE_COLUMNS: tuple[str, ...] = tuple(f"{p}.{n}" for p in PHASE_CODES for n in FEATURE_NAMES)
"""The 48 raw feature columns ``<phase>.<feature>`` in stacked order [x_HS, x_MS, x_TO, x_MSW]
(units of Table II: W, rad, N·m, N²·m²; mean of the two legs)."""
FRAME_COLUMNS: tuple[str, ...] = (FRAME_ID_COLUMNS + SETTING_KEYS + FRAME_RATING_COLUMNS
                                  + FRAME_FEATURE_COLUMNS)
"""Every column :meth:`Dataset.from_frame` reads from the rows frame (others are ignored); the
setting columns are physical (deg, km/h, –, kg)."""
SUBJECT_FRAME_COLUMNS: tuple[str, ...] = (("subject",) + tuple(f"ipg_{k}" for k in SETTING_KEYS)
                                          + ("height_m", "mass_kg"))
"""The subjects frame: code, the initial physiological gait per setting (physical), and
optionally height (m) and body mass (kg)."""
_FIXED_KEYS = frozenset(s.key for s in FIXED_SETTINGS)


class DatasetError(ValueError):
    """A training data set with inconsistent shapes or values; the message names the field (the
    column of a frame) and, where one row is at fault, the row (0-based, in input order)."""

    def __init__(self, message: str, field: str | None = None, row: int | None = None) -> None:
        super().__init__(message)
        self.field = field
        self.row = row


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
            raise DatasetError(f"features of row {i} contain NaN or inf", "features", i)
        if not np.all(np.isfinite(self.settings)):
            i = int(np.flatnonzero(~np.isfinite(self.settings).all(axis=1))[0])
            raise DatasetError(f"settings of row {i} contain NaN or inf", "settings", i)
        rf = r.astype(float)
        bad = ~np.isfinite(rf) | (rf != np.round(rf)) | (rf < 1) | (rf > 3)
        if bad.any():
            i, j = map(int, np.argwhere(bad)[0])
            raise DatasetError(
                f"ratings must be integers 1..3; row {i}, phase {PHASES[j].value} is {r[i, j]!r}",
                "ratings", i,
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
                "settings", i,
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

    @classmethod
    def from_arrays(
        cls,
        features: Any,
        settings: Any,
        ratings: Any,
        subject: Sequence[str] | np.ndarray,
        condition: Sequence[str | int] | np.ndarray,
        rater: Sequence[str] | np.ndarray,
        physiological: Mapping[str, Any],
        anthropometrics: Mapping[str, Any] | None = None,
    ) -> Dataset:
        """A data set from plain arrays, one row per rating sample.

        Args:
            features: (N, 4, 12) or stacked (N, 48) raw features, PHASES × FEATURE_NAMES
                (Table II units: W, rad, N·m, N²·m²), mean of the two legs.
            settings: (N, 7) physical settings in SETTINGS order (deg, deg, deg, deg, km/h, –,
                kg), or a mapping setting key → (N,) (the fixed settings guidance_force and
                pelvic may be present and are ignored).
            ratings: (N, 4) integer ratings 1..3, PHASES order.
            subject, condition, rater: (N,) subject codes, condition ids (unique within a
                subject; the rows of one condition must share features and settings) and rater
                names.
            physiological: subject code → its initial physiological gait (7,) physical, or a
                mapping setting key → value.
            anthropometrics: subject code → (height m, body mass kg); optional, also per subject.

        Raises:
            DatasetError naming the field (``field``, a setting key where one is at fault) and
            the row (``row``).
        """
        feats = np.asarray(features, dtype=float)
        if feats.ndim == 2 and feats.shape[1] == _N_PHASES * N_FEATURES:
            feats = feats.reshape(-1, _N_PHASES, N_FEATURES)
        bad = ~np.isfinite(feats)
        if feats.ndim == 3 and bad.any():
            i, j, k = map(int, np.argwhere(bad)[0])
            raise DatasetError(f"features row {i}: {PHASE_CODES[j]}.{FEATURE_NAMES[k]} is "
                               f"{feats[i, j, k]!r}, not a finite number", "features", i)
        if isinstance(settings, Mapping):
            settings = np.column_stack([_finite(settings[k], k) for k in _setting_keys(settings)])
        else:
            settings = np.asarray(settings, dtype=float)
            if settings.ndim == 2 and settings.shape[1] == N_SETTINGS:
                for k, key in enumerate(SETTING_KEYS):
                    _finite(settings[:, k], key)
        phys = {str(c): _setting_vector(v, c) for c, v in dict(physiological).items()}
        _check_conditions(feats, settings, np.asarray(subject).astype(str), np.asarray(condition))
        return cls(feats, settings, np.asarray(ratings), np.asarray(subject), np.asarray(condition),
                   np.asarray(rater), phys, dict(anthropometrics or {}))

    @classmethod
    def from_frame(
        cls,
        rows: Any,
        subjects: Any = None,
        *,
        physiological: Mapping[str, Any] | None = None,
        anthropometrics: Mapping[str, Any] | None = None,
    ) -> Dataset:
        """A data set from a pandas DataFrame (or anything with ``columns`` and ``frame[name]
        .to_numpy()``) in the tidy layout, one row per rating sample.

        Args:
            rows: columns :data:`FRAME_COLUMNS`: ``subject``, ``condition``, ``rater``; the seven
                setting keys (physical units); one rating column per phase (``HS``, ``MS``,
                ``TO``, ``MSW``, integers 1..3); 48 feature columns ``<phase>.<feature>``
                (raw, Table II units). Other columns are ignored.
            subjects: a frame with :data:`SUBJECT_FRAME_COLUMNS`, one row per subject:
                ``subject``, ``ipg_<setting>`` for the seven settings, and optionally
                ``height_m`` and ``mass_kg`` (a subject whose height or mass is empty has no
                anthropometrics). Give it, or the two mappings below.
            physiological, anthropometrics: as in :meth:`from_arrays`, instead of ``subjects``.

        Raises:
            DatasetError naming the column (``field``) and the row (``row``, 0-based position
            in the frame) of the first problem: a missing column, an empty identifier, a value
            that is not a number, a rating that is not 1, 2 or 3.
        """
        _require(rows, FRAME_COLUMNS, "rows")
        ids = {c: _labels(rows[c].to_numpy(), c) for c in FRAME_ID_COLUMNS}
        settings = {k: _finite(rows[k].to_numpy(), k) for k in SETTING_KEYS}
        ratings = np.column_stack([_rating_column(rows[c].to_numpy(), c) for c in FRAME_RATING_COLUMNS])
        features = np.column_stack([_finite(rows[c].to_numpy(), c) for c in FRAME_FEATURE_COLUMNS])
        if subjects is not None:
            if physiological is not None or anthropometrics is not None:
                raise DatasetError("give the subjects frame or the physiological and "
                                   "anthropometrics mappings, not both", "subjects")
            physiological, anthropometrics = _subjects_frame(subjects)
        if physiological is None:
            raise DatasetError("from_frame needs the subjects frame or the physiological "
                               "mapping (each subject's initial physiological gait)", "physiological")
        return cls.from_arrays(features, settings, ratings, ids["subject"], ids["condition"],
                               ids["rater"], physiological, anthropometrics)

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


def _finite(values: Any, column: str) -> np.ndarray:
    """(N,) float values of ``column``; the first one that is not a finite number is refused
    with its row."""
    raw = np.asarray(values).reshape(-1)
    try:
        out = raw.astype(float)
    except (TypeError, ValueError):
        out = np.array([_to_float(v) for v in raw])
    bad = np.flatnonzero(~np.isfinite(out))
    if bad.size:
        i = int(bad[0])
        raise DatasetError(f"column {column!r}, row {i}: {raw[i]!r} is not a finite number",
                           column, i)
    return out


def _to_float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def _rating_column(values: Any, column: str) -> np.ndarray:
    """(N,) int ratings of ``column``; anything but 1, 2, 3 is refused with its row."""
    raw = np.asarray(values).reshape(-1)
    r = np.array([_to_float(v) for v in raw])
    bad = np.flatnonzero(~np.isin(r, (1.0, 2.0, 3.0)))
    if bad.size:
        i = int(bad[0])
        raise DatasetError(f"column {column!r}, row {i}: rating {raw[i]!r} is not 1, 2 or 3",
                           column, i)
    return r.astype(np.int64)


def _labels(values: Any, column: str) -> np.ndarray:
    """(N,) identifiers of ``column``; an empty one (None, NaN, blank) is refused with its row."""
    raw = np.asarray(values, dtype=object).reshape(-1)
    for i, v in enumerate(raw):
        if v is None or (isinstance(v, float) and not np.isfinite(v)) or not str(v).strip():
            raise DatasetError(f"column {column!r}, row {i}: the {column} is empty", column, i)
    return raw


def _require(frame: Any, columns: Sequence[str], what: str) -> None:
    missing = [c for c in columns if c not in set(map(str, frame.columns))]
    if missing:
        raise DatasetError(f"the {what} frame has no column(s) {', '.join(map(repr, missing))}",
                           missing[0])


def _setting_keys(mapping: Mapping[str, Any]) -> tuple[str, ...]:
    """SETTING_KEYS, after checking that ``mapping`` has each of them and no unknown key."""
    missing = [k for k in SETTING_KEYS if k not in mapping]
    if missing:
        raise DatasetError(f"settings: no value for {', '.join(missing)}", missing[0])
    unknown = [str(k) for k in mapping if k not in SETTING_KEYS and k not in _FIXED_KEYS]
    if unknown:
        raise DatasetError(f"settings: unknown setting {unknown[0]!r}", unknown[0])
    return SETTING_KEYS


def _setting_vector(values: Any, subject: str) -> np.ndarray:
    """One subject's (7,) physical settings from a sequence or a mapping by key."""
    if isinstance(values, Mapping):
        return np.array([float(_finite([values[k]], k)[0]) for k in _setting_keys(values)])
    return np.asarray(values, dtype=float)


def _subjects_frame(frame: Any) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """physiological and anthropometrics mappings of a :data:`SUBJECT_FRAME_COLUMNS` frame."""
    ipg_cols = SUBJECT_FRAME_COLUMNS[1:1 + N_SETTINGS]
    _require(frame, ("subject", *ipg_cols), "subjects")
    codes = _labels(frame["subject"].to_numpy(), "subject").astype(str)
    dup = [i for i, c in enumerate(codes) if c in codes[:i]]
    if dup:
        raise DatasetError(f"column 'subject', row {dup[0]}: subject {codes[dup[0]]!r} appears "
                           "twice", "subject", dup[0])
    ipg = np.column_stack([_finite(frame[c].to_numpy(), c) for c in ipg_cols])
    body: dict[str, np.ndarray] = {}
    if "height_m" in set(map(str, frame.columns)) or "mass_kg" in set(map(str, frame.columns)):
        _require(frame, ("height_m", "mass_kg"), "subjects")
        hm = np.column_stack([[_to_float(v) for v in frame[c].to_numpy()]
                              for c in ("height_m", "mass_kg")])
        body = {c: hm[i] for i, c in enumerate(codes) if np.all(np.isfinite(hm[i]))}
    return dict(zip(codes, ipg, strict=True)), body


def _check_conditions(features: np.ndarray, settings: np.ndarray, subject: np.ndarray,
                      condition: np.ndarray) -> None:
    """The rows of one (subject, condition) must share features and settings (one recording)."""
    if features.ndim != 3 or settings.ndim != 2 or not (len(features) == len(settings)
                                                        == len(subject) == len(condition)):
        return  # the shapes are refused, with their names, by Dataset itself
    first: dict[tuple[str, str], int] = {}
    for i, key in enumerate(zip(subject, condition.astype(str), strict=True)):
        j = first.setdefault(key, i)
        if j != i and not (np.allclose(features[i], features[j], rtol=1e-9, atol=1e-12)
                           and np.allclose(settings[i], settings[j], rtol=1e-9, atol=1e-12)):
            raise DatasetError(f"condition {key[1]!r} of subject {key[0]!r}: row {i} has other "
                               f"features or settings than row {j} (one condition is one "
                               "recording)", "condition", i)
