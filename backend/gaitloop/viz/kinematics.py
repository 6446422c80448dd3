"""Planar forward kinematics of the two orthosis legs, treadmill geometry and phase colours.

Pure numpy; no viser, no database. Used by the 3D viewer and testable by hand.

World frame (metres): **x** forward (walking direction), **y** lateral (the left leg at +y),
**z** up; the treadmill belt is the plane z = 0. The legs move in their sagittal (x–z) planes.

Angles follow the recording convention (:mod:`gaitloop.core.signals`), in degrees here because
the live ``measurement`` events carry degrees: hip flexion +, knee flexion +. The thigh makes the
angle θ_h with the downward vertical (forward +), the shank θ_s = θ_h − θ_k; with the Lokomat's
foot lifters the foot stays at a right angle to the shank (neutral ankle), its sole at the ankle
height below the ankle joint.

Segment lengths are fractions of body height H (Winter, *Biomechanics and Motor Control of Human
Movement*, 4th ed. 2009, Table 4.1 / Fig. 4.1): thigh 0.245·H, shank
0.246·H, ankle height 0.039·H, foot length 0.152·H. Two display-only choices are not from Winter:
the ankle sits a quarter of the foot length in front of the heel, and the hip joint centres are
0.10·H apart.

Phases: the gait index (right-leg clock, %) selects the four rated windows of the paper's Fig. 5
(:data:`gaitloop.core.phases.PHASE_WINDOWS`); the left leg runs half a period later,
GI_left = (GI + 50) mod 100. The clinical gait cycle is c = (GI − 35) mod 100 (heel strike at
GI ≈ 35 %, as in the simulator, docs/simulator.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gaitloop.core.phases import PHASE_WINDOWS, PHASES, Phase

__all__ = [
    "ANKLE_HEIGHT_FRACTION",
    "FOOT_FRACTION",
    "HEEL_FRACTION",
    "HIP_WIDTH_FRACTION",
    "HS_GAIT_INDEX",
    "NEUTRAL_COLOR",
    "PHASE_COLORS",
    "SHANK_FRACTION",
    "SIDES",
    "THIGH_FRACTION",
    "BodyPose",
    "LegPose",
    "Segments",
    "Treadmill",
    "body_pose",
    "clinical_percent",
    "leg_gait_index",
    "leg_pose",
    "phase_at",
    "phase_color",
    "phase_indices",
    "segment_transform",
    "treadmill",
    "wheel_arcs",
    "wheel_position",
]

# Winter 2009, Table 4.1 (segment length / body height).
THIGH_FRACTION = 0.245
SHANK_FRACTION = 0.246
ANKLE_HEIGHT_FRACTION = 0.039
FOOT_FRACTION = 0.152
# Display-only assumptions (not Winter): ankle a quarter of the foot length in front of the heel;
# hip joint centres 0.10·H apart (≈ 17 cm at 1.72 m).
HEEL_FRACTION = 0.25
HIP_WIDTH_FRACTION = 0.10
HS_GAIT_INDEX = 35.0  # gait index (%) at heel strike
SIDES: tuple[str, str] = ("left", "right")


@dataclass(frozen=True)
class Segments:
    """Segment dimensions of one subject (m)."""

    height: float
    thigh: float
    shank: float
    ankle_height: float
    foot: float
    hip_width: float

    @classmethod
    def from_height(cls, height_m: float) -> Segments:
        h = float(height_m)
        if not (np.isfinite(h) and 0.5 <= h <= 2.6):
            raise ValueError(f"body height must be 0.5–2.6 m, got {height_m!r}")
        return cls(h, THIGH_FRACTION * h, SHANK_FRACTION * h, ANKLE_HEIGHT_FRACTION * h,
                   FOOT_FRACTION * h, HIP_WIDTH_FRACTION * h)

    @property
    def leg_length(self) -> float:
        """Hip joint to sole with the leg straight: thigh + shank + ankle height."""
        return self.thigh + self.shank + self.ankle_height


@dataclass(frozen=True)
class LegPose:
    """Joint positions of one leg, each (..., 3) in the world frame."""

    hip: np.ndarray
    knee: np.ndarray
    ankle: np.ndarray
    heel: np.ndarray
    toe: np.ndarray

    def segments(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The three rigid segments as (proximal, distal) point pairs."""
        return {"thigh": (self.hip, self.knee), "shank": (self.knee, self.ankle),
                "foot": (self.heel, self.toe)}

    def lowest_z(self) -> np.ndarray:
        return np.minimum(self.heel[..., 2], self.toe[..., 2])


@dataclass(frozen=True)
class BodyPose:
    """Both legs and the pelvis (the line between the hip joint centres)."""

    legs: dict[str, LegPose]
    pelvis_height: np.ndarray  # (...,) z of the hip joint centres

    @property
    def pelvis(self) -> tuple[np.ndarray, np.ndarray]:
        return self.legs["left"].hip, self.legs["right"].hip


def _vec(x: np.ndarray, y: np.ndarray | float, z: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.stack(np.broadcast_arrays(x, np.full_like(x, y) if np.isscalar(y) else y, z), -1)


def leg_pose(hip_deg, knee_deg, seg: Segments, hip_xyz=(0.0, 0.0, 0.0)) -> LegPose:
    """Forward kinematics of one leg from hip and knee angles (deg, scalars or arrays).

    ``hip_xyz`` is the hip joint centre (3,) or (..., 3). Returns positions of the same leading
    shape as the angles.
    """
    th = np.radians(np.asarray(hip_deg, dtype=float))
    ts = th - np.radians(np.asarray(knee_deg, dtype=float))
    hip = np.broadcast_to(np.asarray(hip_xyz, dtype=float), th.shape + (3,)).copy()
    y = hip[..., 1]
    thigh_dir = _vec(np.sin(th), 0.0, -np.cos(th))
    shank_dir = _vec(np.sin(ts), 0.0, -np.cos(ts))
    forward = _vec(np.cos(ts), 0.0, np.sin(ts))  # along the sole, ⟂ shank
    knee = hip + seg.thigh * thigh_dir
    ankle = knee + seg.shank * shank_dir
    sole = ankle + seg.ankle_height * shank_dir
    heel = sole - HEEL_FRACTION * seg.foot * forward
    toe = sole + (1.0 - HEEL_FRACTION) * seg.foot * forward
    for p in (knee, ankle, heel, toe):
        p[..., 1] = y
    return LegPose(hip, knee, ankle, heel, toe)


def body_pose(angles: dict[str, tuple[object, object]], seg: Segments,
              pelvis_x: float = 0.0, on_ground: bool = True) -> BodyPose:
    """Both legs from ``{"left": (hip_deg, knee_deg), "right": (...)}``.

    With ``on_ground`` the pelvis height is chosen per sample so that the lower foot touches the
    belt (z = 0): the loaded leg carries the pelvis, as the Lokomat's pelvis module lets it.
    Otherwise the hips are at ``seg.leg_length``.
    """
    rel = {s: leg_pose(*angles[s], seg, (0.0, 0.0, 0.0)) for s in SIDES}
    if on_ground:
        height = -np.minimum(rel["left"].lowest_z(), rel["right"].lowest_z())
    else:
        height = np.full(np.shape(rel["left"].hip[..., 0]), seg.leg_length)
    legs = {}
    for s in SIDES:
        y = seg.hip_width / 2 * (1.0 if s == "left" else -1.0)
        shift = _vec(np.full_like(height, pelvis_x), y, height)
        p = rel[s]
        legs[s] = LegPose(p.hip + shift, p.knee + shift, p.ankle + shift, p.heel + shift,
                          p.toe + shift)
    return BodyPose(legs, height)


# --- gait index and phases -----------------------------------------------------------------

def leg_gait_index(gi, side: str):
    """The leg's own gait index: the right leg's is the robot's, the left runs half a period
    later (GI + 50) mod 100."""
    if side not in SIDES:
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    g = np.asarray(gi, dtype=float)
    out = g % 100.0 if side == "right" else (g + 50.0) % 100.0
    return float(out) if out.ndim == 0 else out


def clinical_percent(gi, hs_gait_index: float = HS_GAIT_INDEX):
    """Clinical % gait cycle c = (GI − hs_gait_index) mod 100 for a gait index GI (%); heel strike
    at GI = 35 by default."""
    out = np.mod(np.asarray(gi, dtype=float) - hs_gait_index, 100.0)
    return float(out) if out.ndim == 0 else out


def phase_indices(gi) -> np.ndarray:
    """Index into PHASES of the window each gait index (%) lies in, −1 outside all windows."""
    g = np.mod(np.asarray(gi, dtype=float), 100.0)
    out = np.full(g.shape, -1, dtype=np.int64)
    for i, p in enumerate(PHASES):
        lo, hi = PHASE_WINDOWS[p]
        out[(g >= lo) & (g < hi)] = i
    return out


def phase_at(gi: float) -> Phase | None:
    """The rated phase whose window [start, end) contains the gait index, or None."""
    i = int(phase_indices(np.asarray(float(gi))))
    return None if i < 0 else PHASES[i]


# Colour-blind-safe (Okabe–Ito) phase colours, RGB 0–255.
PHASE_COLORS: dict[Phase, tuple[int, int, int]] = {
    Phase.HS: (230, 159, 0),     # orange
    Phase.MS: (0, 158, 115),     # bluish green
    Phase.TO: (213, 94, 0),      # vermillion
    Phase.MSW: (0, 114, 178),    # blue
}
NEUTRAL_COLOR: tuple[int, int, int] = (150, 150, 158)


def phase_color(phase: Phase | None) -> tuple[int, int, int]:
    return NEUTRAL_COLOR if phase is None else PHASE_COLORS[phase]


# --- treadmill, transforms, the gait-index wheel ----------------------------------------------

@dataclass(frozen=True)
class Treadmill:
    """The belt as a box whose top face is the plane z = 0."""

    center: tuple[float, float, float]
    dimensions: tuple[float, float, float]  # length (x), width (y), thickness (z)

    @property
    def top(self) -> float:
        return self.center[2] + self.dimensions[2] / 2


def treadmill(seg: Segments, thickness: float = 0.04) -> Treadmill:
    """A belt long enough for the steps (≈ 2.4 leg lengths) and wide enough for both feet."""
    length = 2.4 * (seg.thigh + seg.shank)
    width = max(0.5, 3.0 * seg.hip_width)
    return Treadmill((0.0, 0.0, -thickness / 2), (length, width, thickness))


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of a proper rotation matrix (3, 3)."""
    t = np.trace(R)
    if t > 0:
        s = np.sqrt(t + 1.0) * 2
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def segment_transform(p, q) -> tuple[np.ndarray, np.ndarray, float]:
    """(centre, wxyz, length) placing a body whose axis is local +z from point p to point q."""
    p, q = np.asarray(p, dtype=float), np.asarray(q, dtype=float)
    d = q - p
    length = float(np.linalg.norm(d))
    if length < 1e-12:
        return (p + q) / 2, np.array([1.0, 0.0, 0.0, 0.0]), 0.0
    z = d / length
    helper = np.array([0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return (p + q) / 2, _quat_from_matrix(np.column_stack([x, y, z])), length


def wheel_position(gi, radius: float = 1.0) -> np.ndarray:
    """Point on the gait-index wheel (x–z plane), 0 % at the top, clockwise seen from −y."""
    a = 2 * np.pi * np.asarray(gi, dtype=float) / 100.0
    return np.stack([radius * np.sin(a), np.zeros_like(a), radius * np.cos(a)], -1)


def wheel_arcs(radius: float = 1.0, step: float = 1.0) -> tuple[np.ndarray, np.ndarray, list]:
    """Line segments (N, 2, 3) and colours (N, 2, 3) of the wheel: the four windows coloured,
    the rest neutral; plus label anchors [(Phase, position, text)] at each window's middle."""
    edges = np.arange(0.0, 100.0 + step / 2, step)
    a, b = edges[:-1], edges[1:]
    pts = np.stack([wheel_position(a, radius), wheel_position(b, radius)], 1)
    idx = phase_indices((a + b) / 2)
    cols = np.array([phase_color(None if i < 0 else PHASES[i]) for i in idx], dtype=np.uint8)
    labels = []
    for p in PHASES:
        lo, hi = PHASE_WINDOWS[p]
        labels.append((p, wheel_position((lo + hi) / 2, radius * 1.35), p.value))
    return pts, np.repeat(cols[:, None, :], 2, axis=1), labels

