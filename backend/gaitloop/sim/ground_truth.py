"""An independent ground truth of gait quality (docs/simulator.md, "Ground truth").

Not derived from the rating model: a Lokomat Gait Profile Score (L-GPS, after Baker et al. 2009)
— the RMS over 51 time-normalised points (0, 2, …, 100 % GC) of hip and knee angles of both legs
between the imposed curves and the subject's physiological curves at the current speed — plus the
kinetic/clinical terms a kinematic score cannot see (slip, drag, clearance, buckling, bouncing,
cadence and speed), each in units of its just-noticeable scale. The combined index is

    GT = √( (L-GPS / 1.6°)² + Σ_k term_k² )

with 1.6° the GPS minimal clinically important difference (Baker et al. 2012). Lower is better;
the simulated "control" population (subjects at their IPG) scores ≈ 0.5–1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .observables import _preferred_at, observe
from .physiology import IDX, reference_curves
from .subjects import Subject

__all__ = ["GPS_MCID_DEG", "GroundTruth", "ground_truth"]

GPS_MCID_DEG = 1.6
_C51 = np.linspace(0.0, 100.0, 51)
_KINETIC = ("step", "slipping", "dragging", "clearance", "buckling", "bouncing", "speed")


@dataclass(frozen=True)
class GroundTruth:
    """Ground truth of one steady walk.

    Attributes:
        lgps_deg: Lokomat GPS (deg).
        gvs_deg: per-variable scores (hip_left, knee_left, hip_right, knee_right), deg.
        terms: kinetic/clinical terms in units of s_o.
        index: combined index (dimensionless, lower is better).
    """

    lgps_deg: float
    gvs_deg: tuple[float, float, float, float]
    terms: dict[str, float]
    index: float


def ground_truth(subject: Subject, settings: np.ndarray) -> GroundTruth:
    """Ground truth of ``subject`` walking at physical ``settings`` (7,)."""
    u = np.asarray(settings, dtype=float)
    p = np.array(_preferred_at(subject, round(float(u[IDX["speed"]]), 3)))
    hip_u, knee_u = reference_curves(u, subject, _C51)
    hip_p, knee_p = reference_curves(p, subject, _C51)
    gvs = []
    for side in range(2):
        off_h, off_k = subject.side_offset[side]
        gvs.append(float(np.sqrt(np.mean((hip_u - hip_p - off_h) ** 2))))
        gvs.append(float(np.sqrt(np.mean((knee_u - knee_p - off_k) ** 2))))
    lgps = float(np.sqrt(np.mean(np.square(gvs))))
    obs = observe(subject, u)
    terms = {k: float(abs(obs.scaled[list(obs.as_dict()).index(k)])) for k in _KINETIC}
    index = float(np.sqrt((lgps / GPS_MCID_DEG) ** 2 + sum(t**2 for t in terms.values())))
    return GroundTruth(lgps, (gvs[0], gvs[1], gvs[2], gvs[3]), terms, index)
