"""The walking part of a client's scene: treadmill, live legs, ghost legs and the gait-index
wheel, built once per body height and moved every frame.

Nodes (under :data:`~gaitloop.viz.state.NODE_ROOT`): ``treadmill``,
``{live,ghost}/{left,right}/{thigh,shank,foot,hip,knee,ankle}``, ``{live,ghost}/pelvis``,
``wheel/{ring,labels/...,title,left,right}``, ``phase_label``. The live thigh, shank and foot
take the colour of the phase each leg is in (paper Fig. 5 windows); the ghost is translucent
blue, beside (``GHOST_BESIDE_X`` in front) or over the live legs.
"""

from __future__ import annotations

import numpy as np

from gaitloop.core.phases import PHASE_LABELS
from gaitloop.viz import kinematics as kin
from gaitloop.viz.state import NODE_ROOT, ClientState, TrialState, remove_nodes

__all__ = ["GHOST_BESIDE_X", "build_body", "build_wheel", "render"]

GHOST_BESIDE_X = 0.6  # m in front of the live legs
LIVE_COLOR = (70, 72, 80)
GHOST_COLOR = (120, 190, 255)
BELT_COLOR = (45, 48, 55)


def build_wheel(cv: ClientState) -> None:
    """The gait-index wheel (the four windows of Fig. 5) left of the legs, and the phase label."""
    sc = cv.client.scene
    pts, cols, labels = kin.wheel_arcs(radius=0.22)
    wheel_at = np.array([-0.85, 0.0, 0.95])
    sc.add_line_segments(f"{NODE_ROOT}/wheel/ring", pts + wheel_at, cols, thickness=0.018)
    for p, pos, text in labels:
        sc.add_label(f"{NODE_ROOT}/wheel/labels/{p.value}", text, position=pos + wheel_at,
                     font_screen_scale=0.8, anchor="center-center")
    sc.add_label(f"{NODE_ROOT}/wheel/title", "gait index (right leg; left = +50 %)",
                 position=wheel_at + (0.0, 0.0, -0.36), font_screen_scale=0.65,
                 anchor="center-center")
    for side, color in (("right", (20, 20, 20)), ("left", (130, 130, 130))):
        cv.handles[f"wheel/{side}"] = sc.add_icosphere(
            f"{NODE_ROOT}/wheel/{side}", radius=0.028, color=color, position=wheel_at)
    cv.handles["wheel/at"] = wheel_at
    cv.handles["phase_label"] = sc.add_label(f"{NODE_ROOT}/phase_label", "",
                                             position=(0.0, 0.0, 1.25),
                                             anchor="bottom-center", font_screen_scale=1.1)


def build_body(cv: ClientState, seg: kin.Segments) -> None:
    """(Re)build the treadmill and both leg layers for segment lengths ``seg`` (ghost hidden)."""
    sc = cv.client.scene
    cv.seg = seg
    remove_nodes(cv, ("live/", "ghost/", "treadmill"))
    tm = kin.treadmill(seg)
    cv.handles["treadmill"] = sc.add_box(f"{NODE_ROOT}/treadmill", color=BELT_COLOR,
                                         dimensions=tm.dimensions, position=tm.center,
                                         cast_shadow=False)
    radius = {"thigh": 0.055, "shank": 0.042, "foot": 0.03, "pelvis": 0.05}
    for layer, color, opacity in (("live", LIVE_COLOR, None), ("ghost", GHOST_COLOR, 0.35)):
        length = {"thigh": seg.thigh, "shank": seg.shank, "foot": seg.foot,
                  "pelvis": seg.hip_width}
        h = cv.handles
        h[f"{layer}/pelvis"] = sc.add_cylinder(
            f"{NODE_ROOT}/{layer}/pelvis", radius=radius["pelvis"], height=length["pelvis"],
            color=color, opacity=opacity, cast_shadow=False)
        for side in kin.SIDES:
            for part in ("thigh", "shank", "foot"):
                h[f"{layer}/{side}/{part}"] = sc.add_cylinder(
                    f"{NODE_ROOT}/{layer}/{side}/{part}", radius=radius[part],
                    height=length[part], color=color, opacity=opacity, cast_shadow=False)
            for joint in ("hip", "knee", "ankle"):
                h[f"{layer}/{side}/{joint}"] = sc.add_icosphere(
                    f"{NODE_ROOT}/{layer}/{side}/{joint}", radius=0.06 if joint == "hip"
                    else 0.05, color=(230, 230, 235) if layer == "live" else color,
                    opacity=opacity, subdivisions=2, cast_shadow=False)
        if layer == "ghost":
            for k, hd in h.items():
                if k.startswith("ghost/"):
                    hd.visible = False
    cv.colors.clear()


def _pose(seg: kin.Segments, hl: float, kl: float, hr: float, kr: float,
          x: float = 0.0) -> kin.BodyPose:
    """Body pose from hip/knee angles (deg) of the left and right leg, pelvis at ``x`` (m)."""
    return kin.body_pose({"left": (hl, kl), "right": (hr, kr)}, seg, pelvis_x=x)


def _place(cv: ClientState, layer: str, pose: kin.BodyPose) -> None:
    h = cv.handles
    for side in kin.SIDES:
        leg = pose.legs[side]
        for part, (p, q) in leg.segments().items():
            pos, wxyz, _ = kin.segment_transform(p, q)
            hd = h[f"{layer}/{side}/{part}"]
            hd.position, hd.wxyz = pos, wxyz
        for joint in ("hip", "knee", "ankle"):
            h[f"{layer}/{side}/{joint}"].position = getattr(leg, joint)
    left, right = pose.pelvis
    pos, wxyz, _ = kin.segment_transform(right, left)
    h[f"{layer}/pelvis"].position, h[f"{layer}/pelvis"].wxyz = pos, wxyz


def render(cv: ClientState, t: TrialState | None) -> None:
    """One frame: the live legs at the client's current sample (phase colours, wheel, label)
    and the ghost at the same gait index, shown or hidden (one atomic scene update)."""
    if cv.seg is None:
        return
    gi, hl, kl, hr, kr = cv.sample
    c = cv.client
    with c.atomic():
        _place(cv, "live", _pose(cv.seg, hl, kl, hr, kr))
        label = []
        for side in kin.SIDES:
            g = kin.leg_gait_index(gi, side)
            phase = kin.phase_at(g)
            col = kin.PHASE_COLORS[phase] if phase is not None else LIVE_COLOR
            if cv.colors.get(side) != col:
                cv.colors[side] = col
                for part in ("thigh", "shank", "foot"):
                    cv.handles[f"live/{side}/{part}"].color = col
            if phase is not None:
                label.append(f"{side} leg: {phase.value} ({PHASE_LABELS[phase]})")
            cv.handles[f"wheel/{side}"].position = (
                kin.wheel_position(g, 0.22) + cv.handles["wheel/at"])
        text = " · ".join(label) or "between rated phases"
        if cv.colors.get("label") != text:
            cv.colors["label"] = text
            cv.handles["phase_label"].text = text
        ghost = t.ghost if t is not None else None
        show = bool(cv.show_ghost and ghost is not None)
        if show:
            a = ghost.at(gi)
            _place(cv, "ghost", _pose(
                cv.seg, a["hip_angle_left"], a["knee_angle_left"], a["hip_angle_right"],
                a["knee_angle_right"], GHOST_BESIDE_X if cv.ghost_beside else 0.0))
        if cv.ghost_key != show:
            cv.ghost_key = show
            for k, hd in cv.handles.items():
                if k.startswith("ghost/"):
                    hd.visible = show
