"""Virtual subjects: anthropometrics in the paper's ranges and hidden gait preferences.

Anthropometric ranges are those of the paper's data collection (§IV-B: 158–193 cm, 52–93 kg,
aged 25–62). Segment proportions follow Winter's (Dempster) table (Winter 2009, Table 4.1).
The hidden preferences (all [PROP]; distributions in docs/simulator.md) are random effects drawn
once per subject and are not a deterministic function of height and weight: preferred
dimensionless speed, walk-ratio factor, hip offset, knee ROM and offset, body-weight-support
fraction, a small per-side shape perturbation of the preferred joint curves, the subject's residual
muscle tone (gains), the share of the stance load carried by the robot, and the cuff/shoe
compliance.

The initial physiological gait (IPG) — the grid settings a therapist would choose — is derived from
these preferences by :func:`gaitloop.sim.physiology.ipg_settings`; it is one point of the subject's
physiological region, which extends along the speed axis (slower or faster walking with the cadence
and hip ROM adjusted accordingly is physiological too, within the subject's comfortable speeds).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["AGE_RANGE", "HEIGHT_RANGE_M", "MASS_RANGE_KG", "Subject", "chart_body", "sample_subject",
           "sample_subjects"]

HEIGHT_RANGE_M = (1.58, 1.93)
MASS_RANGE_KG = (52.0, 93.0)
AGE_RANGE = (25, 62)
G = 9.81


@dataclass(frozen=True, eq=False)
class Subject:
    """One virtual subject.

    Public attributes (what a clinic records): ``code``, ``height_m``, ``mass_kg``, ``age``, ``sex``.
    Hidden attributes (what only the simulator knows) are prefixed in the docs as "hidden":

    Attributes:
        v_hat_pref: hidden preferred dimensionless speed v/√(g·L) (≈ 0.20).
        wr_factor: hidden multiplicative walk-ratio factor (log-normal, sd 0.08).
        hip_offset_pref: hidden preferred thigh-curve centre, deg.
        knee_rom_pref: hidden preferred knee ROM at the preferred speed, deg.
        knee_offset_pref: hidden preferred minimum knee flexion, deg.
        bws_frac_pref: hidden preferred body-weight support as a fraction of body mass.
        hip_rom_bias: hidden multiplicative deviation of the preferred hip ROM from exact
            treadmill synchronisation (sd 3 %).
        shape: hidden per-side shape perturbations, array (2 sides, 2 joints, 2, 3): cosine and
            sine coefficients (deg) of harmonics 1–3; side order (left, right), joints (hip, knee).
        side_offset: hidden per-side preferred offset shifts (deg), shape (2 sides, 2 joints).
        tone_hip, tone_knee: hidden residual muscle-tone stiffness of a passive subject, N·m/deg
            (pulling towards the preferred curve).
        robot_load_share: hidden share α0 of the stance-load joint torque carried by the orthosis.
        cuff_stiffness: hidden shear stiffness of cuffs, soft tissue and shoe, N/m.
        friction: hidden effective foot–belt friction coefficient μ.
        variability: hidden stride-to-stride variability scale (1 = typical).
    """

    code: str
    height_m: float
    mass_kg: float
    age: int
    sex: str
    v_hat_pref: float
    wr_factor: float
    hip_offset_pref: float
    knee_rom_pref: float
    knee_offset_pref: float
    bws_frac_pref: float
    hip_rom_bias: float
    shape: np.ndarray = field(repr=False)
    side_offset: np.ndarray = field(repr=False)
    tone_hip: float = 0.6
    tone_knee: float = 0.4
    robot_load_share: float = 0.25
    cuff_stiffness: float = 3000.0
    friction: float = 0.3
    variability: float = 1.0

    # --- anthropometry (Winter) -------------------------------------------------------------
    @property
    def leg_length_m(self) -> float:
        """Trochanter-to-floor leg length L ≈ 0.530·H (m)."""
        return 0.530 * self.height_m

    @property
    def thigh_m(self) -> float:
        return 0.245 * self.height_m

    @property
    def shank_m(self) -> float:
        return 0.246 * self.height_m

    @property
    def ankle_height_m(self) -> float:
        return 0.039 * self.height_m

    @property
    def foot_m(self) -> float:
        return 0.152 * self.height_m

    @property
    def preferred_speed_kmh(self) -> float:
        """Hidden preferred treadmill speed v* = 3.6·v̂*·√(g·L) in km/h."""
        return 3.6 * self.v_hat_pref * float(np.sqrt(G * self.leg_length_m))

    def public(self) -> dict[str, Any]:
        """What a clinic would record about the subject."""
        return {
            "code": self.code,
            "height_m": round(self.height_m, 3),
            "mass_kg": round(self.mass_kg, 1),
            "age": self.age,
            "sex": self.sex,
        }


def sample_subject(rng: np.random.Generator, code: str) -> Subject:
    """Draw one subject from ``rng`` (see module docstring for the distributions)."""
    sex = "female" if rng.random() < 0.5 else "male"
    mean_h = 1.66 if sex == "female" else 1.79
    height = float(np.clip(rng.normal(mean_h, 0.07), *HEIGHT_RANGE_M))
    bmi = float(rng.normal(23.5, 2.5))
    mass = float(np.clip(bmi * height**2, *MASS_RANGE_KG))
    age = int(rng.integers(AGE_RANGE[0], AGE_RANGE[1] + 1))
    v_hat = float(np.clip(rng.normal(0.20, 0.025), 0.15, 0.26))
    shape = rng.normal(0.0, 1.0, size=(2, 2, 2, 3)) * np.array([0.9, 0.5, 0.3])  # SD ≈ 1.5° total
    # the two sides share most of the perturbation (a subject has one gait), plus a small asymmetry
    shape[1] = 0.8 * shape[0] + 0.6 * shape[1]
    return Subject(
        code=code,
        height_m=height,
        mass_kg=mass,
        age=age,
        sex=sex,
        v_hat_pref=v_hat,
        wr_factor=float(np.exp(rng.normal(0.0, 0.08))),
        hip_offset_pref=float(rng.normal(4.0, 1.5)),
        knee_rom_pref=float(58.0 + 30.0 * (v_hat - 0.20) + rng.normal(0.0, 3.0)),
        knee_offset_pref=float(np.clip(rng.normal(3.0, 1.0), 0.5, 7.0)),
        bws_frac_pref=float(np.clip(rng.normal(0.35, 0.07), 0.15, 0.55)),
        hip_rom_bias=float(np.exp(rng.normal(0.0, 0.03))),
        shape=shape,
        side_offset=rng.normal(0.0, 0.7, size=(2, 2)),
        tone_hip=float(rng.lognormal(np.log(0.6), 0.3)) * mass / 75.0,
        tone_knee=float(rng.lognormal(np.log(0.4), 0.3)) * mass / 75.0,
        robot_load_share=float(np.clip(rng.normal(0.25, 0.05), 0.1, 0.4)),
        cuff_stiffness=float(rng.lognormal(np.log(3000.0), 0.2)),
        friction=float(np.clip(rng.normal(0.3, 0.04), 0.2, 0.4)),
        variability=float(rng.lognormal(0.0, 0.2)),
    )


def chart_body(subject: Subject) -> tuple[float, float]:
    """(height m, mass kg) as a clinic records them (:meth:`Subject.public`'s rounding)."""
    pub = subject.public()
    return float(pub["height_m"]), float(pub["mass_kg"])


def sample_subjects(n: int, seed: int | np.random.Generator, prefix: str = "S") -> list[Subject]:
    """Draw ``n`` subjects reproducibly from ``seed`` (int or Generator); codes S-01, S-02, …"""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return [sample_subject(rng, f"{prefix}-{i + 1:02d}") for i in range(n)]
