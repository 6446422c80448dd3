"""Normative sagittal thigh and knee templates over the gait cycle.

Six-harmonic Fourier fits of the speed-binned mean curves of Schwartz, Rozumalski & Trost (2008),
J Biomech 41:1639 (children, overground; redistributed in the biomechZoo toolbox), for the
"VerySlow" (v̂ = 0.172) and "Slow" (v̂ = 0.290) bins that bracket the Lokomat speed range.
Thigh = hip flexion − pelvic tilt, because the Lokomat holds the pelvis upright. Angles in
degrees, c = clinical % gait cycle with 0 at initial contact.

The templates are normalised: the thigh template ``s_h`` spans [−½, ½] (ROM 1, centre 0), the knee
template ``s_k`` spans [0, 1]. Between the two bins the shapes are blended linearly in v̂; outside
they are held at the nearer bin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["KNEE", "THIGH", "V_HAT_BINS", "FourierCurve", "Template", "blend_weight", "template"]

V_HAT_BINS = (0.172, 0.290)  # dimensionless speed v/√(gL) of Schwartz VerySlow and Slow


@dataclass(frozen=True)
class FourierCurve:
    """y(c) = a0 + Σ_k a_k cos(2πkc/100) + b_k sin(2πkc/100), c in % gait cycle, y in degrees."""

    a0: float
    a: tuple[float, ...]
    b: tuple[float, ...]

    def _basis(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        k = np.arange(1, len(self.a) + 1)
        ang = np.multiply.outer(np.asarray(c, dtype=float), 2.0 * np.pi * k / 100.0)
        return k, np.cos(ang), np.sin(ang)

    def value(self, c: np.ndarray) -> np.ndarray:
        """Curve value (deg) at c (% GC), any shape."""
        _, cs, sn = self._basis(c)
        return self.a0 + cs @ np.array(self.a) + sn @ np.array(self.b)

    def derivative(self, c: np.ndarray, order: int = 1) -> np.ndarray:
        """d^order y / dc^order in deg per (% GC)^order."""
        k, cs, sn = self._basis(c)
        w = 2.0 * np.pi * k / 100.0
        a, b = np.array(self.a), np.array(self.b)
        if order == 1:
            return cs @ (b * w) - sn @ (a * w)
        if order == 2:
            return -(cs @ (a * w**2) + sn @ (b * w**2))
        raise ValueError("order must be 1 or 2")


# normative-fourier.txt (derived from Schwartz et al. 2008), THIGH(hip − pelvic tilt) and KNEE.
THIGH = {
    "VerySlow": FourierCurve(
        4.79, (14.22, -0.01, -0.50, 0.04, -0.15, -0.01), (-1.14, -3.43, 0.45, -0.06, 0.02, 0.01)
    ),
    "Slow": FourierCurve(
        6.66, (17.41, -2.55, -0.09, 0.03, -0.26, 0.06), (-3.31, -2.20, 1.49, -0.13, 0.19, 0.05)
    ),
}
KNEE = {
    "VerySlow": FourierCurve(
        16.13, (-0.35, -9.38, -1.69, 0.19, -0.24, 0.01), (-15.45, -0.36, 3.64, 0.71, 0.32, 0.23)
    ),
    "Slow": FourierCurve(
        20.02, (-2.94, -12.20, -0.03, -0.18, -0.49, 0.14), (-18.27, 4.51, 4.59, 0.30, 0.61, 0.26)
    ),
}

_GRID = np.linspace(0.0, 100.0, 2001)


def _normalisers(curve: FourierCurve) -> tuple[float, float]:
    y = curve.value(_GRID)
    return float(y.min()), float(y.max())


_NORM = {
    (name, bin_): _normalisers(curves[bin_])
    for name, curves in (("thigh", THIGH), ("knee", KNEE))
    for bin_ in ("VerySlow", "Slow")
}


def blend_weight(v_hat: float) -> float:
    """Weight of the Slow bin for dimensionless speed v̂ (0 at or below VerySlow, 1 at Slow)."""
    lo, hi = V_HAT_BINS
    return float(np.clip((v_hat - lo) / (hi - lo), 0.0, 1.0))


@dataclass(frozen=True)
class Template:
    """Normalised thigh and knee shapes for one blend weight ``w`` (0 = VerySlow, 1 = Slow)."""

    w: float

    def _mix(self, name: str, c: np.ndarray, order: int) -> np.ndarray:
        curves = THIGH if name == "thigh" else KNEE
        out = np.zeros(np.shape(c))
        for bin_, wt in (("VerySlow", 1.0 - self.w), ("Slow", self.w)):
            if wt == 0.0:
                continue
            lo, hi = _NORM[(name, bin_)]
            rom = hi - lo
            if order == 0:
                y = curves[bin_].value(c)
                base = 0.5 * (lo + hi) if name == "thigh" else lo
                out = out + wt * (y - base) / rom
            else:
                out = out + wt * curves[bin_].derivative(c, order) / rom
        return out

    def hip(self, c: np.ndarray, order: int = 0) -> np.ndarray:
        """s_h(c) ∈ [−½, ½] (order 0) or its derivative per (% GC)^order."""
        return self._mix("thigh", c, order)

    def knee(self, c: np.ndarray, order: int = 0) -> np.ndarray:
        """s_k(c) ∈ [0, 1] (order 0) or its derivative per (% GC)^order."""
        return self._mix("knee", c, order)


def template(v_hat: float) -> Template:
    """The blended template for dimensionless treadmill speed v̂."""
    return Template(blend_weight(v_hat))
