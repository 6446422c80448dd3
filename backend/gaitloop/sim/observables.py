"""Clinical observables of a walk: what a therapist sees (docs/simulator.md, "Observables").

Every observable is a deviation from the subject's hidden physiological gait *at the current
treadmill speed* (see :mod:`gaitloop.sim.physiology`), so that a slower or faster gait with the
cadence and hip ROM adjusted is physiological too (paper §VI, Scenario 2). Each observable has a
"just noticeable" scale s_o; a phase's deviation is D_p = √(Σ_o W_{p,o}·(O_o/s_o)²) with
W = 1 for the phases where the fault shows and 0.3 for adjacent ones (table ``PHASE_WEIGHTS``).

The observables are computed from the steady-state reference geometry, not from the recorded
signals — they stand for what the therapist's eyes see, independently of the features the method
learns from.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from gaitloop.core.protocol import OBSERVATION_LABELS

from .physiology import (
    C_GRID,
    IDX,
    K_ORTHOSIS_HZ,
    leg_geometry,
    preferred_settings,
    preferred_stride_m,
    reference_curves,
    stance_excursion_m,
    stance_fraction,
    v_hat,
)
from .subjects import G, Subject

__all__ = [
    "K_HARNESS",
    "OBSERVABLES",
    "OBSERVATIONS",
    "PHASE_WEIGHTS",
    "SCALES",
    "Observables",
    "observation_strengths",
    "observations",
    "observe",
]

K_HARNESS = 15000.0  # N/m, vertical stiffness of harness + BWS system [PROP]
CLEARANCE_RESERVE_CM = 4.0  # toe heights above this are clearly safe; losses below it count
MTC_TARGET_CM = 1.3  # minimum toe clearance at the subject's physiological gait (Winter ≈ 1.3 cm)

# name: (s_o, unit, meaning)
OBSERVABLES: dict[str, tuple[float, str, str]] = {
    "step": (0.08, "ln", "stride on the belt v/f vs the preferred stride at this speed (− short, + large)"),
    "hs_timing": (2.5, "%GC", "heel–belt contact time vs physiological (+ late, − early)"),
    "knee_hs": (4.0, "deg", "knee flexion at heel strike vs physiological"),
    "hip_flexion": (4.0, "deg", "peak hip flexion in swing/heel strike vs physiological"),
    "hip_range": (5.0, "deg", "hip excursion (max − min) vs physiological at this speed (− short, + large steps)"),
    "hip_posture": (2.0, "deg", "mean thigh angle over the cycle vs physiological (− held in extension)"),
    "clearance": (15.0, "cm·%GI", "toe clearance lost vs physiological (below a 4 cm reserve), integrated over early/mid swing"),
    "slipping": (0.05, "ln", "foot sliding: orthosis sweeps the foot faster than the belt, beyond cuff compliance"),
    "dragging": (0.05, "ln", "belt drags the loaded foot back faster than the orthosis, beyond compliance"),
    "buckling": (0.15, "-", "knee buckling index (too much load or knee offset)"),
    "bouncing": (0.08, "-", "bouncing index (too much BWS, excited by heel strikes)"),
    "knee_peak": (6.0, "deg", "peak swing knee flexion vs physiological"),
    "speed": (0.15, "ln", "treadmill speed beyond the subject's comfortable band (|ln v/v*| > 0.3)"),
}
SCALES = np.array([v[0] for v in OBSERVABLES.values()])
_NAMES = tuple(OBSERVABLES)

# W_{p,o}: rows PHASES (HS, MS, TO, MSW), columns OBSERVABLES order.
_W = {
    "step": (1.0, 0.3, 1.0, 0.3),
    "hs_timing": (1.0, 0.3, 0.0, 0.3),
    "knee_hs": (1.0, 0.3, 0.0, 0.0),
    "hip_flexion": (1.0, 0.0, 0.3, 1.0),
    "hip_range": (1.0, 0.3, 1.0, 0.3),
    "hip_posture": (0.3, 1.0, 1.0, 0.3),
    "clearance": (0.0, 0.0, 0.5, 1.0),
    "slipping": (0.3, 1.0, 1.0, 0.0),
    "dragging": (0.0, 0.3, 1.0, 1.0),
    "buckling": (1.0, 1.0, 0.0, 0.0),
    "bouncing": (1.0, 1.0, 0.3, 0.0),
    "knee_peak": (0.0, 0.0, 0.3, 1.0),
    "speed": (0.3, 0.3, 0.3, 0.3),
}
PHASE_WEIGHTS = np.array([_W[n] for n in _NAMES]).T  # (4 phases, n observables)


@dataclass(frozen=True)
class Observables:
    """Signed clinical observables of one steady walk.

    Attributes:
        values: shape (13,), in OBSERVABLES order and units.
        slip_ratio: ρ = E_req/E_prov (belt excursion demanded over stance / orthosis excursion).
        mtc_cm: minimum toe clearance over early/mid swing, cm.
        load_ratio: (M − BWS)/(M − BWS*), stance load relative to the physiological one.
    """

    values: np.ndarray
    slip_ratio: float
    mtc_cm: float
    load_ratio: float

    def __getitem__(self, name: str) -> float:
        return float(self.values[_NAMES.index(name)])

    @property
    def scaled(self) -> np.ndarray:
        """values / s_o, shape (13,) (signed)."""
        return self.values / SCALES

    def as_dict(self) -> dict[str, float]:
        return {n: float(v) for n, v in zip(_NAMES, self.values, strict=True)}

    def phase_deviation(self) -> np.ndarray:
        """D_p = √(Σ_o W_{p,o}·(O_o/s_o)²), shape (4,) in PHASES order."""
        return np.sqrt(PHASE_WEIGHTS @ (self.scaled**2))


@lru_cache(maxsize=20000)
def _preferred_at(subject: Subject, speed_kmh: float) -> tuple[float, ...]:
    return tuple(preferred_settings(subject, speed_kmh))


def _swing_geometry(subject: Subject, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Toe and heel heights (m, before calibration) of the swing leg over C_GRID, relative to
    the stance leg (pelvis carried by the longer, loaded leg) including the BWS pelvis lift."""
    hip, knee = reference_curves(u, subject, C_GRID)
    _x, vert = leg_geometry(subject, hip, knee)
    vert_other = np.roll(vert, len(C_GRID) // 2)  # contralateral leg, half a cycle away
    lift = (u[IDX["bws"]] - subject.bws_frac_pref * subject.mass_kg) * G / K_HARNESS
    rel = vert_other - vert + lift
    # toe sits lower than the heel when the shank is inclined backwards (early swing)
    shank = np.radians(hip - knee)
    toe = rel - 0.5 * subject.foot_m * np.clip(-np.sin(shank), 0.0, None)
    heel = rel - 0.25 * subject.foot_m * np.clip(np.sin(shank), 0.0, None)
    return toe, heel


_SWING = (C_GRID >= 62.0) & (C_GRID < 95.0)  # early/mid swing, GI ≈ 0–30
_LATE = np.concatenate([np.flatnonzero(C_GRID >= 80.0), np.flatnonzero(C_GRID < 15.0)])


def _contact_time(heel: np.ndarray) -> float:
    """First crossing of the heel height through 0 from above in late swing (% GC, 0 = nominal
    heel strike; negative = before). Clipped to the window."""
    h = heel[_LATE]
    c = C_GRID[_LATE]
    c = np.where(c >= 80.0, c - 100.0, c)
    below = np.flatnonzero(h <= 0.0)
    if below.size == 0:
        return float(c[-1])
    i = int(below[0])
    if i == 0:
        return float(c[0])
    frac = h[i - 1] / (h[i - 1] - h[i])
    return float(c[i - 1] + frac * (c[i] - c[i - 1]))


@lru_cache(maxsize=4096)
def _calibration(subject: Subject) -> tuple[float, float]:
    """Offsets so that at the preferred gait the MTC is 1.3 cm and heel contact is at 0 % GC."""
    u = np.array(_preferred_at(subject, subject.preferred_speed_kmh))
    toe, heel = _swing_geometry(subject, u)
    toe_cal = MTC_TARGET_CM / 100.0 - float(toe[_SWING].min())
    lo, hi = -0.2, 0.2
    for _ in range(50):  # bisection on the heel offset for contact at 0 % GC
        mid = 0.5 * (lo + hi)
        if _contact_time(heel + mid) > 0.0:
            hi = mid
        else:
            lo = mid
    return toe_cal, 0.5 * (lo + hi)


def _preswing_backsweep(subject: Subject, u: np.ndarray) -> float:
    """Ankle travel (m) in pre-swing that is faster than the belt (the knee flexion pulling the
    still-loaded foot backwards over the belt)."""
    vh = v_hat(subject, u[IDX["speed"]])
    d_st = 100.0 * stance_fraction(vh)
    c = np.linspace(d_st - 20.0, d_st, 40)
    hip, knee = reference_curves(u, subject, c)
    x, _ = leg_geometry(subject, hip, knee)
    dc = c[1] - c[0]
    belt = u[IDX["speed"]] / 3.6 / (K_ORTHOSIS_HZ * u[IDX["orthosis_speed"]]) / 100.0  # m per %GC
    back = -np.diff(x) / dc
    return float(np.sum(np.clip(back - belt, 0.0, None)) * dc)


def observe(subject: Subject, settings: np.ndarray) -> Observables:
    """The clinical observables of the steady walk of ``subject`` at physical ``settings`` (7,)."""
    u = np.asarray(settings, dtype=float)
    v = u[IDX["speed"]]
    f = K_ORTHOSIS_HZ * u[IDX["orthosis_speed"]]
    p = np.array(_preferred_at(subject, round(float(v), 3)))
    hip_u, knee_u = reference_curves(u, subject, C_GRID)
    hip_p, knee_p = reference_curves(p, subject, C_GRID)
    toe_cal, heel_cal = _calibration(subject)
    toe_u, heel_u = _swing_geometry(subject, u)
    toe_p, heel_p = _swing_geometry(subject, p)

    step = np.log((v / 3.6 / f) / preferred_stride_m(subject, v))
    hs_timing = _contact_time(heel_u + heel_cal) - _contact_time(heel_p + heel_cal)
    swing = C_GRID >= 60.0
    knee_hs = float(knee_u[0] - knee_p[0])
    hip_flexion = float(hip_u[swing].max() - hip_p[swing].max())
    hip_range = float(np.ptp(hip_u) - np.ptp(hip_p))
    hip_posture = float(hip_u.mean() - hip_p.mean())
    toe_cm = 100.0 * (toe_u + toe_cal)
    mtc = float(toe_cm[_SWING].min())
    # clearance lost against the physiological gait, counting the reserve up to 4 cm only
    reserve = np.minimum(100.0 * (toe_p + toe_cal), CLEARANCE_RESERVE_CM)
    lost = np.clip(reserve - toe_cm, 0.0, None)[_SWING]
    clearance = float(np.sum(lost) * (C_GRID[1] - C_GRID[0]))

    d_st = stance_fraction(v_hat(subject, v))
    e_req = v / 3.6 * d_st / f
    e_prov = stance_excursion_m(subject, u)
    ln_rho = float(np.log(e_req / e_prov))
    bws_pref = subject.bws_frac_pref * subject.mass_kg
    load = max(subject.mass_kg - u[IDX["bws"]], 0.0)
    load_ratio = load / (subject.mass_kg - bws_pref)
    dead = subject.friction * load * G / subject.cuff_stiffness / e_prov  # compliance dead zone
    preswing = (_preswing_backsweep(subject, u) - _preswing_backsweep(subject, p)) / e_prov
    slipping = max(0.0, -ln_rho - dead) + max(0.0, preswing)
    drag_raw = max(0.0, ln_rho - dead)
    dragging = min(load_ratio, 1.0) * drag_raw
    buckling = max(0.0, load_ratio - 1.15) + 0.15 * max(
        0.0, u[IDX["knee_offset"]] - subject.knee_offset_pref - 2.0
    )
    speed_ratio = v / subject.preferred_speed_kmh
    bouncing = max(0.0, (u[IDX["bws"]] - bws_pref) / subject.mass_kg - 0.05) * speed_ratio**2 + max(
        0.0, 1.0 - load_ratio
    ) * drag_raw
    knee_peak = float(knee_u.max() - knee_p.max())
    ls = np.log(speed_ratio)
    speed = float(np.sign(ls) * max(0.0, abs(ls) - 0.3))
    values = np.array(
        [step, hs_timing, knee_hs, hip_flexion, hip_range, hip_posture, clearance, slipping, dragging,
         buckling, bouncing, knee_peak, speed]
    )
    return Observables(values, float(np.exp(ln_rho)), mtc, float(load_ratio))


# Table VI observations (names and labels: gaitloop.core.protocol.OBSERVATION_LABELS) → the
# simulator's (observable, sign) pairs: sign +1 means a positive value shows it, −1 a negative one,
# 0 either.
OBSERVATIONS: dict[str, tuple[tuple[str, int], ...]] = {
    "limited_clearance": (("clearance", 1), ("knee_peak", -1)),
    "short_steps": (("step", -1), ("hip_range", -1), ("speed", -1)),
    "foot_dragging": (("dragging", 1),),
    "large_steps": (("hip_range", 1), ("hip_flexion", 1), ("step", 1)),
    "late_heel_strike": (("hs_timing", 1), ("hip_posture", 1)),
    "early_heel_strike": (("hs_timing", -1),),
    "hip_extension": (("hip_posture", -1),),
    "bouncing": (("bouncing", 1), ("speed", 1)),
    "foot_slipping": (("slipping", 1),),
    "knee_buckling": (("buckling", 1), ("knee_hs", 1)),
}
assert set(OBSERVATIONS) == set(OBSERVATION_LABELS)


def observation_strengths(obs: Observables) -> dict[str, float]:
    """Strength of each Table VI observation in units of s_o (the largest matching observable)."""
    sc = obs.scaled
    out = {}
    for name, parts in OBSERVATIONS.items():
        vals = []
        for key, sign in parts:
            x = sc[_NAMES.index(key)]
            vals.append(abs(x) if sign == 0 else max(0.0, sign * x))
        out[name] = float(max(vals))
    return out


def observations(obs: Observables, threshold: float = 1.5) -> tuple[str, ...]:
    """The Table VI observations visible at ``threshold``·s_o, strongest first."""
    st = observation_strengths(obs)
    return tuple(sorted((n for n, v in st.items() if v >= threshold), key=lambda n: -st[n]))
