"""Closed-loop trials: the oracle reaches a physiological gait; baselines behave."""

from __future__ import annotations

import numpy as np
import pytest

from gaitloop.sim.baselines import HeuristicRecommender, OracleRecommender
from gaitloop.sim.protocols import SCENARIOS
from gaitloop.sim.subjects import sample_subjects
from gaitloop.sim.therapist import VirtualTherapist, sample_raters
from gaitloop.sim.trials import oracle_target, run_trial, summarise


def _trials(make, n_subjects=2, seed=77):
    rng = np.random.default_rng(seed)
    therapist = VirtualTherapist(sample_raters(1, rng)[0], rng)
    out = []
    for j, s in enumerate(sample_subjects(n_subjects, seed)):
        for sc in SCENARIOS:
            out.append(run_trial(s, sc, make(s), therapist, seed=1000 * j + sc.number))
    return out


@pytest.fixture(scope="module")
def oracle_trials():
    return _trials(lambda s: OracleRecommender(oracle_target(s)))


def test_oracle_reaches_physiological_gait(oracle_trials) -> None:
    summary = summarise(oracle_trials)
    assert summary["reached_share"] >= 95.0, summary
    assert summary["ground_truth"]["end"] < summary["ground_truth"]["start"]
    assert all(t.steps[-1].stop for t in oracle_trials)


def test_heuristic_trials_are_reproducible() -> None:
    a = summarise(_trials(lambda s: HeuristicRecommender(), n_subjects=1, seed=5))
    b = summarise(_trials(lambda s: HeuristicRecommender(), n_subjects=1, seed=5))
    assert a == b
    assert a["trials"] == 10 and a["agree"] + a["disagree"] + a["unsure"] + a["no_response"] > 0


def test_trials_output_carries_every_baseline() -> None:
    from gaitloop.sim.closed_loop import run_study_trials
    from gaitloop.sim.study import simulate_study

    dataset = simulate_study(3, seed=31).to_dataset()
    out = run_study_trials(dataset, 1, seed=4, scenarios=[1, 6], cap=4, recommender="paper")
    assert set(out["baselines"]) == {"heuristic", "mean_reversion", "random", "oracle", "oracle_jump"}
    for b in out["baselines"].values():
        assert {"trials", "apt", "improved", "not_degraded", "reached", "reached_share",
                "ground_truth"} <= set(b)
        assert b["trials"] == 2
    assert out["table7"]["overall"]["trials"] == 2
    assert set(out["agreement"]) == {"agree", "disagree", "unsure"}
