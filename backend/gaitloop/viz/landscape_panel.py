"""The reward-landscape panel of a client's scene (the paper's Fig. 3, top), right of the legs.

The surface of :func:`~gaitloop.viz.landscape.reward_landscape` for the client's chosen phase at
the trial's latest features: a 0.9 m square (x along ∇r, y along the W eigenvector), height
0.6 m over the clipped reward range, the rating boundaries as level lines on the surface and on
the base, the current point and the control law's gradient arrow. Nodes ``landscape/...``;
without a model or features, one explanatory label.
"""

from __future__ import annotations

import numpy as np

from gaitloop.core.phases import PHASES
from gaitloop.viz import kinematics as kin
from gaitloop.viz.feed import TrialView
from gaitloop.viz.landscape import contour_segments, reward_landscape, surface_mesh
from gaitloop.viz.state import NODE_ROOT, ClientState, remove_nodes

__all__ = ["build_landscape"]


def build_landscape(cv: ClientState, view: TrialView | None) -> None:
    """Replace the client's landscape nodes for ``view`` and the client's phase."""
    sc = cv.client.scene
    remove_nodes(cv, ("landscape/",))
    model = view.model if view is not None else None
    if model is None or view.features is None:
        if view is not None:
            cv.handles["landscape/label"] = sc.add_label(
                f"{NODE_ROOT}/landscape/label",
                "reward landscape: after the first measurement" if model is not None
                else "reward landscape: no model parameters", position=(1.45, 0.0, 0.6),
                anchor="center-center", font_screen_scale=0.8)
        return
    j = PHASES.index(cv.phase)
    x = np.asarray(model.scale(np.asarray(view.features, dtype=float)))[j]
    rm = model.rewards[j]
    land = reward_landscape(rm, x, alpha=getattr(model.hyper, "alpha", None), n=31)
    size, base, h = 0.9, np.array([1.45, 0.0, 0.25]), 0.6
    hi = float(np.max(land.r))
    lo = max(float(np.min(land.r)), min(land.levels or (land.r0,)) - 1.5, hi - 6.0)
    lo = min(lo, land.r0 - 0.25)

    def z_of(r):
        return h * (np.clip(r, lo, hi) - lo) / max(hi - lo, 1e-9)

    verts, faces = surface_mesh(land, size, z_of)
    c = cv.handles
    c["landscape/surface"] = sc.add_mesh_simple(
        f"{NODE_ROOT}/landscape/surface", verts, faces, color=kin.PHASE_COLORS[cv.phase],
        opacity=0.72, side="double", position=base, cast_shadow=False, receive_shadow=False)
    c["landscape/wire"] = sc.add_mesh_simple(
        f"{NODE_ROOT}/landscape/wire", verts, faces, color=(40, 40, 40), wireframe=True,
        opacity=0.08, position=base, cast_shadow=False, receive_shadow=False)
    c["landscape/base"] = sc.add_box(
        f"{NODE_ROOT}/landscape/base", color=(235, 235, 238), dimensions=(size, size, 0.004),
        position=base - (0, 0, 0.004), cast_shadow=False)
    scale = size / (land.a[-1] - land.a[0])
    for i, level in enumerate(land.levels):
        segs = contour_segments(land.a, land.b, land.r, level)
        if not len(segs):
            continue
        col = (0, 0, 0) if i == 0 else (90, 90, 90)
        for where, z in (("on", float(z_of(np.array(level)))), ("base", 0.002)):
            pts = np.concatenate([segs * scale, np.full(segs.shape[:2] + (1,), z)], -1)
            c[f"landscape/level{i}_{where}"] = sc.add_line_segments(
                f"{NODE_ROOT}/landscape/level{i}_{where}", pts.astype(np.float32),
                col, thickness=0.006 if where == "on" else 0.004, position=base)
    z0 = float(z_of(np.array(land.r0)))
    c["landscape/point"] = sc.add_icosphere(
        f"{NODE_ROOT}/landscape/point", radius=0.025, color=(220, 30, 30),
        position=base + (0.0, 0.0, z0), cast_shadow=False)
    c["landscape/point_base"] = sc.add_icosphere(
        f"{NODE_ROOT}/landscape/point_base", radius=0.015, color=(220, 30, 30),
        position=base, cast_shadow=False)
    arrow = (land.step if land.step else 1.0) * scale
    arrow = float(np.clip(arrow, 0.08, size / 2))
    c["landscape/gradient"] = sc.add_arrows(
        f"{NODE_ROOT}/landscape/gradient",
        np.array([[[0.0, 0.0, 0.003], [arrow, 0.0, 0.003]],
                  [[0.0, 0.0, z0 + 0.01], [arrow, 0.0, z0 + 0.01]]], dtype=np.float32),
        (220, 30, 30), shaft_radius=0.007, head_radius=0.02, head_length=0.04, position=base)
    c["landscape/label"] = sc.add_label(
        f"{NODE_ROOT}/landscape/label",
        f"{cv.phase.value} reward r = {land.r0:.2f} · |∇r| = {land.grad_norm:.2f}",
        position=base + (0.0, 0.0, h + 0.12), anchor="center-center",
        font_screen_scale=0.9)
    c["landscape/axis_a"] = sc.add_label(
        f"{NODE_ROOT}/landscape/axis_a", "→ ∇r direction", position=base + (size / 2, 0, 0),
        anchor="center-left", font_screen_scale=0.75)
    c["landscape/axis_b"] = sc.add_label(
        f"{NODE_ROOT}/landscape/axis_b", "W eigenvector", position=base + (0, size / 2, 0),
        anchor="center-left", font_screen_scale=0.75)
