"""Forward kinematics of the viewer's legs (gaitloop.viz.kinematics), checked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from gaitloop.core.phases import Phase
from gaitloop.viz import kinematics as kin

H = 1.75
SEG = kin.Segments.from_height(H)


def test_segment_lengths_are_winters_fractions_of_height() -> None:
    assert SEG.thigh == pytest.approx(0.245 * H)
    assert SEG.shank == pytest.approx(0.246 * H)
    assert SEG.ankle_height == pytest.approx(0.039 * H)
    assert SEG.foot == pytest.approx(0.152 * H)
    assert SEG.leg_length == pytest.approx((0.245 + 0.246 + 0.039) * H)  # 0.530·H (Winter 2009)
    with pytest.raises(ValueError):
        kin.Segments.from_height(0.0)


def test_straight_leg_hangs_below_the_hip() -> None:
    p = kin.leg_pose(0.0, 0.0, SEG)
    np.testing.assert_allclose(p.knee, [0.0, 0.0, -SEG.thigh], atol=1e-12)
    np.testing.assert_allclose(p.ankle, [0.0, 0.0, -SEG.thigh - SEG.shank], atol=1e-12)
    z_sole = -SEG.leg_length
    np.testing.assert_allclose(p.heel, [-0.25 * SEG.foot, 0.0, z_sole], atol=1e-12)
    np.testing.assert_allclose(p.toe, [0.75 * SEG.foot, 0.0, z_sole], atol=1e-12)


def test_known_angles_give_known_joint_positions() -> None:
    # hip 90° flexion, knee 90° flexion: thigh horizontal forward, shank vertical
    p = kin.leg_pose(90.0, 90.0, SEG, hip_xyz=(0.1, 0.2, 1.0))
    np.testing.assert_allclose(p.knee, [0.1 + SEG.thigh, 0.2, 1.0], atol=1e-12)
    np.testing.assert_allclose(p.ankle, [0.1 + SEG.thigh, 0.2, 1.0 - SEG.shank], atol=1e-12)
    # hip 30°, knee 0°: the whole leg inclined 30° forward
    p = kin.leg_pose(30.0, 0.0, SEG)
    s, c = np.sin(np.radians(30)), np.cos(np.radians(30))
    np.testing.assert_allclose(p.knee, [SEG.thigh * s, 0, -SEG.thigh * c], atol=1e-12)
    np.testing.assert_allclose(p.ankle, [(SEG.thigh + SEG.shank) * s, 0,
                                         -(SEG.thigh + SEG.shank) * c], atol=1e-12)
    # hip −10° (extension), knee 40°: shank at −50°
    p = kin.leg_pose(-10.0, 40.0, SEG)
    ts = np.radians(-50.0)
    np.testing.assert_allclose(p.ankle - p.knee,
                               [SEG.shank * np.sin(ts), 0, -SEG.shank * np.cos(ts)], atol=1e-12)


def test_limb_lengths_are_preserved_and_the_foot_is_square_to_the_shank() -> None:
    rng = np.random.default_rng(0)
    hip = rng.uniform(-30, 40, 500)
    knee = rng.uniform(0, 75, 500)
    p = kin.leg_pose(hip, knee, SEG)
    assert p.knee.shape == (500, 3)
    np.testing.assert_allclose(np.linalg.norm(p.knee - p.hip, axis=1), SEG.thigh)
    np.testing.assert_allclose(np.linalg.norm(p.ankle - p.knee, axis=1), SEG.shank)
    np.testing.assert_allclose(np.linalg.norm(p.toe - p.heel, axis=1), SEG.foot)
    shank = p.ankle - p.knee
    np.testing.assert_allclose(np.einsum("ij,ij->i", shank, p.toe - p.heel), 0.0, atol=1e-12)
    # the knee angle between thigh and shank is the knee flexion
    th, sh = p.knee - p.hip, p.ankle - p.knee
    cos = np.einsum("ij,ij->i", th, sh) / (SEG.thigh * SEG.shank)
    np.testing.assert_allclose(np.degrees(np.arccos(np.clip(cos, -1, 1))), knee, atol=1e-6)


def test_left_leg_runs_half_a_period_after_the_right() -> None:
    def hip_curve(g):  # any periodic curve of a leg's own gait index
        return 10 + 25 * np.sin(2 * np.pi * np.asarray(g) / 100)

    def knee_curve(g):
        return 30 + 28 * np.cos(2 * np.pi * np.asarray(g) / 100)

    gi = np.linspace(0, 99.5, 200)
    ang = {s: (hip_curve(kin.leg_gait_index(gi, s)), knee_curve(kin.leg_gait_index(gi, s)))
           for s in kin.SIDES}
    pose = kin.body_pose(ang, SEG, on_ground=False)
    left, right = pose.legs["left"], pose.legs["right"]
    shift = 100  # +50 % of the gait index = 100 samples of 0.5 %
    for name in ("knee", "ankle", "toe", "heel"):
        a = getattr(left, name)
        b = np.roll(getattr(right, name), -shift, axis=0)
        np.testing.assert_allclose(a[:, [0, 2]], b[:, [0, 2]], atol=1e-9)
        np.testing.assert_allclose(a[:, 1] - b[:, 1], SEG.hip_width)
    assert kin.leg_gait_index(30.0, "left") == 80.0
    assert kin.leg_gait_index(60.0, "left") == 10.0
    assert kin.leg_gait_index(130.0, "right") == 30.0


def test_the_lower_foot_touches_the_belt() -> None:
    pose = kin.body_pose({"left": (25.0, 60.0), "right": (-10.0, 5.0)}, SEG)
    lows = [float(pose.legs[s].lowest_z()) for s in kin.SIDES]
    assert min(lows) == pytest.approx(0.0, abs=1e-12)
    assert lows[0] > 0.02  # the swinging left foot is clear of the belt
    left, right = pose.pelvis
    assert left[1] - right[1] == pytest.approx(SEG.hip_width)
    assert left[2] == right[2] == pytest.approx(float(pose.pelvis_height))
    tm = kin.treadmill(SEG)
    assert tm.top == pytest.approx(0.0)


def test_phase_windows_follow_fig_5() -> None:
    cases = {0.0: None, 9.5: Phase.MSW, 21.4: Phase.MSW, 21.5: None, 34.5: Phase.HS,
             47.49: Phase.HS, 47.5: Phase.MS, 65.49: Phase.MS, 65.5: None, 84.5: Phase.TO,
             92.49: Phase.TO, 92.5: None, 140.0: Phase.HS}
    for gi, phase in cases.items():
        assert kin.phase_at(gi) == phase, gi
    np.testing.assert_array_equal(kin.phase_indices([10.0, 40.0, 50.0, 90.0, 70.0]),
                                  [3, 0, 1, 2, -1])
    # at GI 40 the right leg is in heel strike, the left (GI 90) in toe off
    assert kin.phase_at(kin.leg_gait_index(40.0, "left")) == Phase.TO
    assert kin.clinical_percent(35.0) == 0.0 and kin.clinical_percent(20.0) == 85.0
    assert kin.phase_color(None) == kin.NEUTRAL_COLOR
    assert len(set(kin.PHASE_COLORS.values())) == 4


def test_segment_transform_points_local_z_along_the_segment() -> None:
    rng = np.random.default_rng(1)
    for _ in range(50):
        p, q = rng.normal(size=3), rng.normal(size=3)
        centre, wxyz, length = kin.segment_transform(p, q)
        w, x, y, z = wxyz
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(R @ [0, 0, 1], (q - p) / np.linalg.norm(q - p), atol=1e-9)
        np.testing.assert_allclose(centre, (p + q) / 2)
        assert length == pytest.approx(np.linalg.norm(q - p))


def test_wheel_colours_the_four_windows() -> None:
    pts, cols, labels = kin.wheel_arcs(radius=1.0, step=0.5)
    assert pts.shape == (200, 2, 3) and cols.shape == (200, 2, 3)
    np.testing.assert_allclose(np.linalg.norm(pts, axis=2), 1.0)
    coloured = (cols[:, 0] != np.array(kin.NEUTRAL_COLOR)).any(axis=1).sum()
    assert coloured == 2 * (12 + 13 + 18 + 8)  # window widths in %, 0.5 % steps
    assert [p for p, _, _ in labels] == [Phase.HS, Phase.MS, Phase.TO, Phase.MSW]
    np.testing.assert_allclose(kin.wheel_position(25.0), [1.0, 0.0, 0.0], atol=1e-12)
