"""The jump oracle (``oracle_jump``): forward's move sizes with exact knowledge of the IPG."""

from __future__ import annotations

import numpy as np
import pytest

from gaitloop.core.settings import SETTING_KEYS, SETTINGS
from gaitloop.sim.baselines import JumpOracleRecommender, OracleRecommender
from gaitloop.sim.protocols import SCENARIOS
from gaitloop.sim.subjects import sample_subjects
from gaitloop.sim.therapist import VirtualTherapist, sample_raters
from gaitloop.sim.trials import make_context, oracle_target, run_trial, summarise

STEP = np.array([s.step for s in SETTINGS])
TARGET = np.array([41.0, 2.0, 56.0, 4.0, 1.8, 0.47, 30.0])  # on the grid, inside every range


def _ctx(settings, ratings=(2, 2, 2, 2), locked=(), bounds=None):
    return make_context(np.zeros((4, 12)), np.asarray(settings, float), 0, {}, locked=locked,
                        bounds=bounds, ratings=ratings)


def _moved(rec, current):
    diff = np.flatnonzero(~np.isclose(rec.proposed, current))
    assert len(diff) == 1, rec.proposed
    k = int(diff[0])
    return SETTING_KEYS[k], round(float((rec.proposed[k] - current[k]) / STEP[k]))


def test_moves_the_largest_gap_by_the_rounded_gap() -> None:
    u = TARGET.copy()
    u[0] -= 2 * STEP[0]  # hip ROM 2 steps low
    u[3] += 1 * STEP[3]  # knee offset 1 step high
    rec = JumpOracleRecommender(TARGET).recommend(_ctx(u))
    assert rec.strategy == "oracle_jump" and not rec.stop and rec.direction == 1
    assert _moved(rec, u) == ("hip_rom", 2)


def test_move_is_capped_per_setting_and_bws_moves_up_to_three_steps() -> None:
    u = TARGET.copy()
    u[4] += 6 * STEP[4]  # speed 6 steps high: capped at 2
    rec = JumpOracleRecommender(TARGET).recommend(_ctx(u))
    assert _moved(rec, u) == ("speed", -2)
    u = TARGET.copy()
    u[6] -= 5 * STEP[6]  # BWS 25 kg low: 3 steps = 15 kg
    assert _moved(JumpOracleRecommender(TARGET).recommend(_ctx(u)), u) == ("bws", 3)
    one = JumpOracleRecommender(TARGET, max_steps=(1,) * 7).recommend(_ctx(u))
    assert _moved(one, u) == ("bws", 1)


def test_bounds_shorten_the_move_and_a_lock_passes_to_the_next_gap() -> None:
    u = TARGET.copy()
    u[0] -= 2 * STEP[0]
    u[2] += 1 * STEP[2]
    bounded = JumpOracleRecommender(TARGET).recommend(_ctx(u, bounds={"hip_rom": (0.0, u[0] + STEP[0])}))
    assert _moved(bounded, u) == ("hip_rom", 1)
    locked = JumpOracleRecommender(TARGET).recommend(_ctx(u, locked=("hip_rom",)))
    assert _moved(locked, u) == ("knee_rom", -1)


def test_stops_when_rated_all_three_or_at_the_target() -> None:
    u = TARGET.copy()
    u[0] -= 2 * STEP[0]
    rated = JumpOracleRecommender(TARGET).recommend(_ctx(u, ratings=(3, 3, 3, 3)))
    assert rated.stop and rated.reason == "rated_physiological" and rated.setting is None
    there = JumpOracleRecommender(TARGET).recommend(_ctx(TARGET + 0.4 * STEP))
    assert there.stop and there.reason == "converged"
    blocked = JumpOracleRecommender(TARGET).recommend(_ctx(u, locked=("hip_rom",)))
    assert blocked.stop and blocked.reason == "blocked"


def test_rejects_bad_max_steps() -> None:
    with pytest.raises(ValueError):
        JumpOracleRecommender(TARGET, max_steps=(2, 2))
    with pytest.raises(ValueError):
        JumpOracleRecommender(TARGET, max_steps=(0,) * 7)


def test_closed_loop_reaches_with_fewer_adaptations_than_the_one_step_oracle() -> None:
    rng = np.random.default_rng(12)
    profile = sample_raters(1, rng)[0]
    out = {}
    for name, make in (("jump", JumpOracleRecommender), ("one", OracleRecommender)):
        trials = []
        for j, s in enumerate(sample_subjects(2, 12)):
            for sc in SCENARIOS:
                therapist = VirtualTherapist(profile, np.random.default_rng([12, j, sc.number]))
                trials.append(run_trial(s, sc, make(oracle_target(s)), therapist, seed=1000 * j + sc.number))
        out[name] = trials
    jump = summarise(out["jump"])
    assert jump["reached_share"] >= 90.0, jump
    assert jump["ground_truth"]["end"] < jump["ground_truth"]["start"]
    assert sum(t.adaptations for t in out["jump"]) < sum(t.adaptations for t in out["one"])
    # every trial ends with the strategy's own stop, never at the cap
    assert all(t.steps[-1].stop for t in out["jump"])


def test_one_step_without_the_rated_stop_moves_as_the_oracle() -> None:
    rng = np.random.default_rng(5)
    for _ in range(50):
        u = TARGET + rng.integers(-3, 4, 7) * STEP
        u = np.clip(u, [s.lo for s in SETTINGS], [s.hi for s in SETTINGS])
        ctx = _ctx(u, ratings=(3, 3, 3, 3), locked=("knee_rom",) if rng.random() < 0.3 else ())
        a = JumpOracleRecommender(TARGET, (1,) * 7, stop_when_rated=False).recommend(ctx)
        b = OracleRecommender(TARGET).recommend(ctx)
        assert (a.setting, a.direction, a.stop, a.reason) == (b.setting, b.direction, b.stop, b.reason)
        np.testing.assert_allclose(a.proposed, b.proposed)


def test_default_move_sizes_are_forwards() -> None:
    from gaitloop.core.forward import ForwardConfig

    assert JumpOracleRecommender(TARGET).max_steps == tuple(ForwardConfig().max_steps)
