"""Steady-state kinematics of the virtual Lokomat and the subject's physiological region.

Conventions: the robot's gait index GI ∈ [0, 100) relates to the clinical gait cycle by
c = (GI − 35) mod 100 (heel strike at GI ≈ 35, toe off near GI ≈ 0). The reference curves are
θ_h = o_h + A_h·s_h(c), θ_k = o_k + A_k·s_k(c) with the normative templates of
:mod:`gaitloop.sim.templates`. The orthosis speed sets the stride frequency, f = k_o·o with
k_o = 1 Hz, so the stride on the belt is v/f.

The physiological region of a subject (hidden): at any treadmill speed v inside the subject's
comfortable band the subject has a preferred stride SL*(v) from the walk ratio (step length /
cadence, Sekiya & Nagasaki 1998; rising below 62 m/min, Murakami & Otaka 2017), hence a preferred
cadence and, through the orthosis geometry, a hip ROM for which treadmill and orthosis are
synchronised. The IPG is that region's point at the preferred speed, snapped to the device grid.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from gaitloop.core.settings import SETTING_KEYS, SETTINGS, as_array

from .subjects import G, Subject
from .templates import template

__all__ = [
    "C_GRID",
    "HS_GI",
    "IDX",
    "K_ORTHOSIS_HZ",
    "clinical_cycle",
    "ipg_settings",
    "leg_geometry",
    "preferred_settings",
    "preferred_stride_m",
    "reference_curves",
    "stance_excursion_m",
    "stance_fraction",
    "v_hat",
]

HS_GI = 35.0  # gait index at heel strike (33–37 plausible)
K_ORTHOSIS_HZ = 1.0  # stride frequency per unit of orthosis speed
ROLL_OVER = 0.6  # share of the foot length rolled over during stance
C_GRID = np.linspace(0.0, 100.0, 200, endpoint=False)  # clinical % GC, 0.5 % resolution
IDX = {k: i for i, k in enumerate(SETTING_KEYS)}


def clinical_cycle(gait_index: np.ndarray) -> np.ndarray:
    """Clinical % gait cycle c = (GI − 35) mod 100 for a gait index in %."""
    return np.mod(np.asarray(gait_index) - HS_GI, 100.0)


def v_hat(subject: Subject, speed_kmh: float) -> float:
    """Dimensionless speed v/√(g·L)."""
    return speed_kmh / 3.6 / float(np.sqrt(G * subject.leg_length_m))


def stance_fraction(vh: float) -> float:
    """Stance share of the cycle: 0.68 at Schwartz VerySlow → 0.62 at Slow (foot-off events)."""
    w = float(np.clip((vh - 0.172) / 0.118, -0.5, 1.0))
    return 0.68 - 0.06 * w


def walk_ratio(subject: Subject, speed_kmh: float) -> float:
    """Walk ratio (m per step/min) at a speed: 0.0064·(H/1.72), rising below 62 m/min."""
    v_mpm = speed_kmh * 1000.0 / 60.0
    slow = 1.0 + 0.3 * max(0.0, 1.0 - v_mpm / 62.0)
    return 0.0064 * (subject.height_m / 1.72) * slow * subject.wr_factor


def preferred_stride_m(subject: Subject, speed_kmh: float) -> float:
    """Preferred stride length SL*(v) = 2·√(v·WR(v)) in m (step² = v·WR since WR = step/cadence)."""
    v_mpm = speed_kmh * 1000.0 / 60.0
    return 2.0 * float(np.sqrt(v_mpm * walk_ratio(subject, speed_kmh)))


def reference_curves(settings: np.ndarray, subject: Subject, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robot reference hip and knee angles (deg) at clinical cycle positions c (% GC)."""
    s = np.asarray(settings, dtype=float)
    tpl = template(v_hat(subject, s[IDX["speed"]]))
    hip = s[IDX["hip_offset"]] + s[IDX["hip_rom"]] * tpl.hip(c)
    knee = s[IDX["knee_offset"]] + s[IDX["knee_rom"]] * tpl.knee(c)
    return hip, knee


def leg_geometry(subject: Subject, hip_deg: np.ndarray, knee_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planar chain with the pelvis fixed: ankle forward position x (m) and the leg's vertical
    extent hip→ankle (m), for thigh angle θ_h (flexion +) and knee flexion θ_k."""
    th = np.radians(hip_deg)
    sh = th - np.radians(knee_deg)
    x = subject.thigh_m * np.sin(th) + subject.shank_m * np.sin(sh)
    vert = subject.thigh_m * np.cos(th) + subject.shank_m * np.cos(sh)
    return x, vert


def stance_excursion_m(subject: Subject, settings: np.ndarray) -> float:
    """Backward excursion of the belt contact point the orthosis provides over stance, E_prov (m):
    ankle travel from heel strike to heel off (≈ 20 % GC before toe off) plus the foot roll-over
    of pre-swing (``ROLL_OVER`` foot lengths)."""
    s = np.asarray(settings, dtype=float)
    d_st = stance_fraction(v_hat(subject, s[IDX["speed"]]))
    c = np.linspace(0.0, 100.0 * d_st - 20.0, 60)
    hip, knee = reference_curves(s, subject, c)
    x, _ = leg_geometry(subject, hip, knee)
    return float(x[0] - x.min()) + ROLL_OVER * subject.foot_m


def preferred_settings(subject: Subject, speed_kmh: float) -> np.ndarray:
    """The subject's (hidden, continuous) physiological settings at treadmill speed v, shape (7,).

    Cadence from the preferred stride, hip ROM solving treadmill–orthosis synchronisation
    E_prov = v·D_st/f (times the subject's small ROM bias), offsets and BWS from the preferences.
    """
    vh = v_hat(subject, speed_kmh)
    sl = preferred_stride_m(subject, speed_kmh)
    f = speed_kmh / 3.6 / sl
    knee_rom = subject.knee_rom_pref + 30.0 * (vh - subject.v_hat_pref)
    u = np.zeros(7)
    u[IDX["hip_offset"]] = subject.hip_offset_pref
    u[IDX["knee_rom"]] = knee_rom
    u[IDX["knee_offset"]] = subject.knee_offset_pref
    u[IDX["speed"]] = speed_kmh
    u[IDX["orthosis_speed"]] = f / K_ORTHOSIS_HZ
    u[IDX["bws"]] = subject.bws_frac_pref * subject.mass_kg
    e_req = sl * stance_fraction(vh)
    roms = np.linspace(10.0, 80.0, 36)
    exc = []
    for a in roms:
        u[IDX["hip_rom"]] = a
        exc.append(stance_excursion_m(subject, u))
    u[IDX["hip_rom"]] = float(np.interp(e_req, exc, roms)) * subject.hip_rom_bias
    return u


@lru_cache(maxsize=4096)
def _ipg_cached(subject: Subject) -> tuple[float, ...]:
    u = preferred_settings(subject, subject.preferred_speed_kmh)
    return tuple(spec.snap(float(v)) for spec, v in zip(SETTINGS, u, strict=True))


def ipg_settings(subject: Subject) -> np.ndarray:
    """The initial physiological gait: the preferred settings at the preferred speed, on the
    device grid (what an experienced therapist tunes at the start of a session), shape (7,)."""
    return as_array(list(_ipg_cached(subject)))
