"""The reward landscape (paper Fig. 3) and the viewer's gait cycles, on hand-checkable models."""

from __future__ import annotations

import numpy as np
import pytest

from gaitloop.core.features import FEATURE_NAMES
from gaitloop.core.phases import PHASE_WINDOWS, PHASES, Phase
from gaitloop.core.reward import RewardModel
from gaitloop.viz.ghost import SOURCE_MODEL, Cycle, mean_cycle, model_ghost
from gaitloop.viz.landscape import contour_segments, reward_landscape, surface_mesh


def _model(n: int = 4, seed: int = 0) -> RewardModel:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    return RewardModel(W=-(A @ A.T + 0.5 * np.eye(n)), w=rng.normal(size=n), b=2.0, levels=3)


def test_directions_are_the_gradient_and_an_orthogonal_eigen_direction() -> None:
    rm = _model()
    x0 = np.array([0.5, -1.0, 0.2, 0.3])
    land = reward_landscape(rm, x0, n=21, alpha=0.5)
    g = rm.gradient(x0)
    np.testing.assert_allclose(land.d1, g / np.linalg.norm(g))
    assert abs(land.d1 @ land.d2) < 1e-12 and np.linalg.norm(land.d2) == pytest.approx(1.0)
    lam = np.linalg.eigvalsh(rm.W)
    assert land.eigenvalue == pytest.approx(lam[np.argmax(np.abs(lam))])
    assert land.step == pytest.approx(0.5 * np.linalg.norm(g))
    # the surface is the model's reward along the two directions
    i, j = 3, 17
    x = x0 + land.a[i] * land.d1 + land.b[j] * land.d2
    assert land.r[i, j] == pytest.approx(rm.value(x))
    mid = land.a.size // 2
    assert land.r[mid, mid] == pytest.approx(land.r0) and land.r0 == pytest.approx(rm.value(x0))
    assert land.levels == (1.5, 2.5)


def test_at_the_maximiser_the_two_most_curved_directions_are_used() -> None:
    rm = _model()
    land = reward_landscape(rm, rm.maximiser(), n=11)
    lam, V = np.linalg.eigh(rm.W)
    order = np.argsort(-np.abs(lam))
    assert abs(abs(land.d1 @ V[:, order[0]]) - 1) < 1e-9
    assert abs(abs(land.d2 @ V[:, order[1]]) - 1) < 1e-9


def test_contours_of_an_isotropic_reward_are_circles() -> None:
    rm = RewardModel(W=-np.eye(3), w=np.zeros(3), b=2.0, levels=2)  # r = 2 − ½‖x‖²
    x0 = np.array([1.0, 0.0, 0.0])  # gradient −x0: the peak is 1 unit along d1
    land = reward_landscape(rm, x0, extent=2.0, n=81)
    segs = contour_segments(land.a, land.b, land.r, 1.5)  # ‖x‖ = 1
    assert len(segs) > 50
    pts = segs.reshape(-1, 2)
    np.testing.assert_allclose(np.hypot(pts[:, 0] - 1.0, pts[:, 1]), 1.0, atol=2e-3)
    verts, faces = surface_mesh(land, 1.0, lambda r: r)
    assert verts.shape == (81 * 81, 3) and faces.shape == (2 * 80 * 80, 3)
    assert verts[:, 0].min() == pytest.approx(-0.5) and faces.max() == 81 * 81 - 1


def test_landscape_rejects_bad_points() -> None:
    with pytest.raises(ValueError):
        reward_landscape(_model(), np.zeros(3))
    with pytest.raises(ValueError):
        reward_landscape(_model(), np.array([np.nan, 0, 0, 0]))


def test_mean_cycle_recovers_a_known_curve() -> None:
    gi = np.mod(np.arange(0, 800) * 0.37, 100.0)
    curve = 20 * np.sin(2 * np.pi * gi / 100)
    cyc = mean_cycle(gi, {"hip_angle_right": curve}, bins=50)
    assert cyc is not None
    np.testing.assert_allclose(cyc.angles["hip_angle_right"],
                               20 * np.sin(2 * np.pi * cyc.gi / 100), atol=0.5)
    assert cyc.at(25.0)["hip_angle_right"] == pytest.approx(20.0, abs=0.5)
    assert mean_cycle(np.array([1.0, 2.0]), {"x": np.array([0.0, 1.0])}) is None


class _Scaler:
    def __init__(self) -> None:
        self.std = np.full((4, 12), 2.0)


class _Steady:
    def __init__(self, M: np.ndarray) -> None:
        self.M = M


class _Model:
    def __init__(self, M: np.ndarray) -> None:
        self.scaler, self.steady_state = _Scaler(), _Steady(M)


def test_model_ghost_shifts_the_phase_the_steady_state_model_links_to_the_setting() -> None:
    # knee_rom (index 2) is predicted from the HS hip angle min and max only
    M = np.zeros((7, 48))
    lo, hi = FEATURE_NAMES.index("hip_angle_min"), FEATURE_NAMES.index("hip_angle_max")
    M[2, lo] = M[2, hi] = 1.0
    for k in (0, 1, 3, 4, 5, 6):  # other settings use other features
        M[k, 12 * 3 + k] = 1.0
    gi = np.arange(200) * 0.5  # holds the window centres 41, 56.5 and 91
    flat = Cycle(gi, {c: np.zeros(200) for c in ("hip_angle_left", "knee_angle_left",
                                                 "hip_angle_right", "knee_angle_right")})
    rec = {"setting": "knee_rom", "from": 45.0, "to": 48.0, "stop": False,
           "proposed": {"knee_rom": 48.0}}
    ghost = model_ghost(flat, _Model(M), rec)
    assert ghost is not None and ghost.source == SOURCE_MODEL
    ds = 3.0 / (77 - 32)
    expected = np.degrees(ds / 2 * 2.0)  # min-norm Δx splits Δs̃ over min and max; × std
    hs_mid = sum(PHASE_WINDOWS[Phase.HS]) / 2
    assert ghost.at(hs_mid)["hip_angle_right"] == pytest.approx(expected)
    assert ghost.at((hs_mid - 50) % 100)["hip_angle_left"] == pytest.approx(expected)
    ms_mid = sum(PHASE_WINDOWS[Phase.MS]) / 2
    assert ghost.at(ms_mid)["hip_angle_right"] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(ghost.angles["knee_angle_right"], 0.0, atol=1e-12)
    assert model_ghost(flat, _Model(M), {"setting": None, "stop": True}) is None
    assert [p.value for p in PHASES] == ["HS", "MS", "TO", "MSW"]


def test_simulated_ghost_follows_the_proposed_hip_rom() -> None:
    from gaitloop.runtime.virtual_device import virtual_body
    from gaitloop.viz.ghost import SOURCE_SIMULATOR, simulated_cycle

    body = virtual_body("S-GHOST", 175, 70, 40, "female")
    base = {"hip_rom": 38.0, "hip_offset": 3.0, "knee_rom": 56.0, "knee_offset": 2.0,
            "speed": 2.0, "orthosis_speed": 0.6, "bws": 25.0}
    a = simulated_cycle(body, base)
    b = simulated_cycle(body, {**base, "hip_rom": 44.0})
    assert a.source == b.source == SOURCE_SIMULATOR
    rom_a, rom_b = (float(np.ptp(c.angles["hip_angle_right"])) for c in (a, b))
    assert rom_b - rom_a == pytest.approx(6.0, abs=1.5)
