"""The robot's input settings (paper Table I) as data.

Seven settings are adapted (in this order everywhere in gaitloop); guidance force and pelvic
displacement stay fixed during physiological walk (paper §IV) and are stored with every condition.
Normalised settings are s̃ = (s − lo) / (hi − lo) ∈ [0, 1].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "FIXED_SETTINGS",
    "N_SETTINGS",
    "SETTINGS",
    "SETTING_HI",
    "SETTING_KEYS",
    "SETTING_LO",
    "SETTING_STEPS",
    "SettingSpec",
    "SettingsError",
    "as_array",
    "as_dict",
    "denormalise",
    "normalise",
    "quantise",
    "setting",
    "snap",
    "validate",
]


class SettingsError(ValueError):
    """A settings vector or value that the device cannot take."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True, slots=True)
class SettingSpec:
    """One input setting of the device.

    Attributes:
        key: machine name used in APIs, files and the database.
        label: human-readable name.
        unit: physical unit ("deg", "km/h", "-", "kg", "%", "cm").
        step: the recommendation step in ``unit`` (one recommendation changes a setting by one
            step; paper Table I's increment, 5 kg for the continuous body-weight support).
        lo, hi: the device range in ``unit`` (inclusive).
        decimals: digits to which values are rounded for display and storage.
        resolution: the smallest change the device takes, in ``unit``: Table I's increment, or
            0.1 kg for the continuous body-weight support. Stored and entered values (current
            settings, initial gaits, safety bounds, applied changes, imports) are checked
            against it, recommendations move by ``step``.
        input_step: one press of a stepper in the UI, in ``unit`` (the resolution, or 1 kg for
            the body-weight support, which can also be typed).
    """

    key: str
    label: str
    unit: str
    step: float
    lo: float
    hi: float
    decimals: int
    resolution: float
    input_step: float

    @property
    def span(self) -> float:
        """Width of the range, hi − lo, in ``unit`` (the normaliser of paper §IV-D)."""
        return self.hi - self.lo

    def snap(self, value: float) -> float:
        """Nearest recommendation-grid value (lo + k·step) inside [lo, hi]."""
        return self._nearest(value, self.step)

    def quantise(self, value: float) -> float:
        """Nearest value the device takes (lo + k·resolution) inside [lo, hi]."""
        return self._nearest(value, self.resolution)

    def at_resolution(self, value: float, tol: float = 1e-6) -> bool:
        """True when ``value`` is inside the range and a multiple of the resolution from lo."""
        if not np.isfinite(value) or value < self.lo - tol or value > self.hi + tol:
            return False
        k = (value - self.lo) / self.resolution
        return abs(k - round(k)) * self.resolution <= tol * max(1.0, abs(value)) + 1e-9

    def resolution_text(self) -> str:
        """E.g. "the 3 deg increments from 23" or "0.1 kg resolution" (for error messages)."""
        if self.resolution < self.step:
            return f"{self.resolution:g} {self.unit} resolution"
        return f"the {self.resolution:g} {self.unit} increments from {self.lo:g}"

    def _nearest(self, value: float, grid: float) -> float:
        if not np.isfinite(value):
            raise SettingsError(f"{self.key}: value {value!r} is not a finite number", self.key)
        k = round((value - self.lo) / grid)
        snapped = min(max(self.lo + k * grid, self.lo), self.hi)
        return round(snapped, self.decimals)


# Paper Table I. The device's body-weight support is continuous (stored to 0.1 kg); a 1-kg change
# rarely changes the gait, so a recommendation moves it by 5 kg.
SETTINGS: tuple[SettingSpec, ...] = (
    SettingSpec("hip_rom", "Hip ROM", "deg", 3.0, 23.0, 59.0, 0, 3.0, 3.0),
    SettingSpec("hip_offset", "Hip offset", "deg", 1.0, -5.0, 10.0, 0, 1.0, 1.0),
    SettingSpec("knee_rom", "Knee ROM", "deg", 3.0, 32.0, 77.0, 0, 3.0, 3.0),
    SettingSpec("knee_offset", "Knee offset", "deg", 1.0, 0.0, 8.0, 0, 1.0, 1.0),
    SettingSpec("speed", "Treadmill speed", "km/h", 0.1, 0.5, 3.0, 1, 0.1, 0.1),
    SettingSpec("orthosis_speed", "Orthosis speed", "-", 0.01, 0.15, 0.80, 2, 0.01, 0.01),
    SettingSpec("bws", "Body-weight support", "kg", 5.0, 0.0, 85.0, 1, 0.1, 1.0),
)
SETTING_KEYS: tuple[str, ...] = tuple(s.key for s in SETTINGS)
N_SETTINGS = len(SETTINGS)

# Fixed during physiological walk (paper §IV: guidance 100 %, pelvic 0 cm).
FIXED_SETTINGS: tuple[SettingSpec, ...] = (
    SettingSpec("guidance_force", "Guidance force", "%", 5.0, 0.0, 100.0, 0, 5.0, 5.0),
    SettingSpec("pelvic", "Pelvic displacement", "cm", 1.0, 0.0, 4.0, 0, 1.0, 1.0),
)
FIXED_DEFAULTS: dict[str, float] = {"guidance_force": 100.0, "pelvic": 0.0}

_BY_KEY = {s.key: s for s in SETTINGS + FIXED_SETTINGS}
# (7,) physical device range and grid step of the adapted settings, in SETTINGS order
SETTING_LO = np.array([s.lo for s in SETTINGS])
SETTING_HI = np.array([s.hi for s in SETTINGS])
SETTING_STEPS = np.array([s.step for s in SETTINGS])
_LO = SETTING_LO
_SPAN = np.array([s.span for s in SETTINGS])


def setting(key: str) -> SettingSpec:
    """The spec of one setting (adapted or fixed) by key; raises SettingsError if unknown."""
    try:
        return _BY_KEY[key]
    except KeyError:
        raise SettingsError(f"unknown setting {key!r}; known: {', '.join(_BY_KEY)}", key) from None


def as_array(values: Mapping[str, float] | Sequence[float] | np.ndarray) -> np.ndarray:
    """Physical settings as an array of shape (7,) in SETTINGS order.

    Accepts a mapping by key (all seven keys required, extra fixed-setting keys ignored) or a
    sequence of seven numbers.
    """
    if isinstance(values, Mapping):
        missing = [k for k in SETTING_KEYS if k not in values]
        if missing:
            raise SettingsError(f"missing settings: {', '.join(missing)}", missing[0])
        unknown = [k for k in values if k not in _BY_KEY]
        if unknown:
            raise SettingsError(f"unknown setting {unknown[0]!r}", unknown[0])
        arr = np.array([float(values[k]) for k in SETTING_KEYS])
    else:
        arr = np.asarray(values, dtype=float).reshape(-1)
        if arr.shape != (N_SETTINGS,):
            raise SettingsError(f"expected {N_SETTINGS} settings, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = SETTING_KEYS[int(np.flatnonzero(~np.isfinite(arr))[0])]
        raise SettingsError(f"{bad}: value is not a finite number", bad)
    return arr


def as_dict(values: Mapping[str, float] | Sequence[float] | np.ndarray) -> dict[str, float]:
    """Physical settings as {key: value} in SETTINGS order, rounded to each setting's decimals."""
    arr = as_array(values)
    return {s.key: round(float(v), s.decimals + 2) for s, v in zip(SETTINGS, arr, strict=True)}


def normalise(values: Mapping[str, float] | Sequence[float] | np.ndarray) -> np.ndarray:
    """Physical settings → s̃ = (s − lo)/(hi − lo), shape (7,) (or (N, 7) for a 2-D array)."""
    if isinstance(values, np.ndarray) and values.ndim == 2:
        return (values - _LO) / _SPAN
    return (as_array(values) - _LO) / _SPAN


def denormalise(values_norm: Sequence[float] | np.ndarray) -> np.ndarray:
    """s̃ → physical settings, same shape as the input ((7,) or (N, 7))."""
    arr = np.asarray(values_norm, dtype=float)
    return arr * _SPAN + _LO


def snap(key: str, value: float) -> float:
    """Nearest recommendation-grid value of setting ``key`` inside its device range."""
    return setting(key).snap(value)


def quantise(key: str, value: float) -> float:
    """Nearest value of setting ``key`` that the device takes, inside its device range."""
    return setting(key).quantise(value)


def validate(
    values: Mapping[str, float],
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> dict[str, float]:
    """Check a full settings mapping against device ranges, resolutions and optional safety bounds.

    Args:
        values: physical values by key (seven adapted keys; fixed keys optional).
        bounds: per-key (lo, hi) safety bounds that narrow the device range for a subject.

    Returns:
        The values in SETTINGS order plus any fixed keys given.

    Raises:
        SettingsError naming the offending key and the rule.
    """
    out = as_dict(as_array(values))
    for key, value in values.items():
        spec = setting(key)
        v = float(value)
        if v < spec.lo - 1e-9 or v > spec.hi + 1e-9:
            raise SettingsError(
                f"{key}: {v:g} {spec.unit} is outside the device range {spec.lo:g}–{spec.hi:g}", key
            )
        if not spec.at_resolution(v):
            raise SettingsError(
                f"{key}: {v:g} {spec.unit} is not a device value ({spec.resolution_text()})", key)
        if bounds and key in bounds:
            lo, hi = bounds[key]
            if v < lo - 1e-9 or v > hi + 1e-9:
                raise SettingsError(
                    f"{key}: {v:g} {spec.unit} is outside the subject's safety bounds {lo:g}–{hi:g}",
                    key,
                )
        out[key] = round(v, spec.decimals + 2)
    return out
