"""Joint-torque components of the virtual Lokomat, vectorised over samples.

All functions take per-sample arrays (shape (n,)) of reference angles θ (rad), velocities (rad/s)
and accelerations (rad/s²) of one leg and return torques in N·m (flexion +) that the orthosis
actuator must apply. Segment parameters: Winter's table for the leg (thigh 0.100·M, shank 0.0465·M,
foot 0.0145·M, COM 0.433 from proximal, radii of gyration 0.323 / 0.302) plus an orthosis of 3 kg
(thigh) and 2 kg (shank) [PROP].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .subjects import G, Subject

__all__ = ["LegParameters", "contact_jacobian", "leg_parameters", "load_weight", "passive_torques"]


@dataclass(frozen=True)
class LegParameters:
    """Lumped two-segment leg + orthosis: masses (kg), lengths and COM distances (m), inertias
    about the proximal joint (kg·m²)."""

    m1: float
    m2: float
    l1: float
    l2: float
    r1: float
    r2: float
    i_hip: float
    i_knee: float


def leg_parameters(subject: Subject) -> LegParameters:
    m = subject.mass_kg
    l1, l2 = subject.thigh_m, subject.shank_m
    m_thigh, m_shank = 0.100 * m + 3.0, (0.0465 + 0.0145) * m + 2.0
    r1, r2 = 0.433 * l1, 0.50 * l2
    i_thigh = m_thigh * (r1**2 + (0.323 * l1) ** 2)
    i_shank = m_shank * (r2**2 + (0.302 * l2) ** 2)
    return LegParameters(m_thigh, m_shank, l1, l2, r1, r2, i_thigh + m_shank * l1**2, i_shank)


def passive_torques(
    p: LegParameters, th_h: np.ndarray, th_k: np.ndarray, acc_h: np.ndarray, acc_k: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Gravity + (diagonal) inertia torques to move the free leg along the reference."""
    sh = th_h - th_k
    g_h = G * ((p.m1 * p.r1 + p.m2 * p.l1) * np.sin(th_h) + p.m2 * p.r2 * np.sin(sh))
    g_k = -G * p.m2 * p.r2 * np.sin(sh)
    return p.i_hip * acc_h + g_h, p.i_knee * acc_k + g_k


def contact_jacobian(
    p: LegParameters, th_h: np.ndarray, th_k: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """∂(x, y)/∂(θ_h, θ_k) of the ankle relative to the hip: (dx_h, dx_k, dy_h, dy_k)."""
    sh = th_h - th_k
    dx_h = p.l1 * np.cos(th_h) + p.l2 * np.cos(sh)
    dx_k = -p.l2 * np.cos(sh)
    dy_h = p.l1 * np.sin(th_h) + p.l2 * np.sin(sh)
    dy_k = -p.l2 * np.sin(sh)
    return dx_h, dx_k, dy_h, dy_k


def load_weight(c: np.ndarray, stance_pct: float) -> np.ndarray:
    """Share of the (unsupported) body weight on this leg over the clinical cycle c (% GC): ramps
    up over loading response (0–12 %), 1 in single support, ramps down over pre-swing, 0 in swing
    (double-support windows from the Schwartz VS/S events)."""
    ds = max(stance_pct - 50.0, 5.0)
    up = np.clip(c / ds, 0.0, 1.0)
    down = np.clip((stance_pct - c) / ds, 0.0, 1.0)
    return np.where(c < stance_pct, np.minimum(up, down), 0.0)
