"""The core closed loop (``gaitloop.core.runner``) with the virtual Lokomat and the virtual
therapist is the loop of ``simulate trials``: ``run_trial`` gives the records of a loop spelled
out here from the plant's and the therapist's own methods (set the settings, record, extract,
rate, observe, recommend, answer), in the order ``simulate trials`` has always played them."""

from __future__ import annotations

import numpy as np
import pytest

from gaitloop.core.control import Visit
from gaitloop.core.features import extract_features
from gaitloop.core.forward import ForwardRecommender, train_forward
from gaitloop.core.model import train_model
from gaitloop.core.protocol import TRANSIENT_S, WALK_S
from gaitloop.core.recommendation import StepContext
from gaitloop.core.runner import HasGroundTruth, Plant, Rater, run_loop, to_records
from gaitloop.core.synthetic import synthetic_study
from gaitloop.core.trials import table7
from gaitloop.sim.baselines import HeuristicRecommender
from gaitloop.sim.ground_truth import ground_truth
from gaitloop.sim.plant import VirtualLokomat
from gaitloop.sim.protocols import SCENARIOS, scenario_settings
from gaitloop.sim.subjects import chart_body, sample_subjects
from gaitloop.sim.therapist import VirtualTherapist, sample_raters
from gaitloop.sim.trial_therapist import TrialTherapist
from gaitloop.sim.trials import run_trial

CAP = 4


def _rng(*key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(list(key)))


def _reference(subject, scenario, strategy, profile, seed):
    """(settings, ratings, ground truth, setting, direction, response, stop, physiological)
    per measurement, from the plant's and the therapist's methods directly."""
    watcher = TrialTherapist(subject, VirtualTherapist(profile, _rng(seed, 1)), _rng(seed, 2))
    settings = np.asarray(scenario_settings(subject, scenario), dtype=float)
    lokomat = VirtualLokomat(subject, settings, seed=seed)
    height, mass = chart_body(subject)
    rows, visits = [], []
    for k in range(CAP + 1):
        lokomat.set_settings(settings)
        x = extract_features(lokomat.record(WALK_S), skip_s=TRANSIENT_S).mean_legs()
        rated = watcher.rate(settings)
        row = [settings.copy(), rated, ground_truth(subject, settings).index, None, 0, None,
               False, bool(np.all(rated == 3))]
        rows.append(row)
        if k == CAP:
            break
        seen = watcher.observations()
        ctx = StepContext(x, settings.copy(), step_index=k, observations=seen,
                          ratings=rated.copy(), history=tuple(visits), height_m=height,
                          mass_kg=mass)
        visits.append(Visit(settings.copy(), rated.copy(), x.copy()))
        rec = strategy.recommend(ctx)
        if rec.stop:
            row[6] = True
            row[7] = row[7] or watcher.judge_final()
            break
        row[3:6] = rec.setting, int(rec.direction), watcher.respond(rec.setting, rec.direction)
        settings = np.asarray(rec.proposed, dtype=float)
    return rows


@pytest.fixture(scope="module")
def forward_model():
    data = synthetic_study(n_subjects=4, raters=2, seed=8)
    return train_forward(data, train_model(data), members=2, seed=3)


def test_the_virtual_lokomat_and_therapist_implement_the_protocols():
    subject = sample_subjects(1, 2)[0]
    profile = sample_raters(1, _rng(2))[0]
    plant = VirtualLokomat(subject, scenario_settings(subject, SCENARIOS[0]), seed=1)
    rater = TrialTherapist(subject, VirtualTherapist(profile, _rng(1)), _rng(2))
    assert isinstance(plant, Plant) and isinstance(plant, HasGroundTruth)
    assert isinstance(rater, Rater)


@pytest.mark.parametrize("strategy", ["heuristic", "forward"])
def test_run_trial_is_the_core_loop_on_the_virtual_lokomat(strategy, forward_model):
    subjects = sample_subjects(2, 41)
    profile = sample_raters(1, _rng(41))[0]
    make = {"heuristic": HeuristicRecommender,
            "forward": lambda: ForwardRecommender(forward_model)}[strategy]
    trials, n_steps = [], 0
    for j, subject in enumerate(subjects):
        for scenario in (SCENARIOS[1], SCENARIOS[6]):
            seed = 100 * j + scenario.number
            trial = run_trial(subject, scenario, make(), VirtualTherapist(profile, _rng(seed, 1)),
                              seed, cap=CAP, walk_rng=_rng(seed, 2))
            expected = _reference(subject, scenario, make(), profile, seed)
            assert len(trial.steps) == len(expected)
            for step, row in zip(trial.steps, expected, strict=True):
                np.testing.assert_array_equal(step.settings, row[0])
                np.testing.assert_array_equal(step.ratings, row[1])
                assert step.ground_truth == row[2]
                assert (step.setting, step.direction, step.response, step.stop,
                        step.physiological) == tuple(row[3:])
            n_steps += len(trial.steps)
            trials.append(trial)
    assert n_steps > len(trials)  # the strategies did move, so the comparison saw steps

    # the same records and Table VII from run_loop called directly
    direct = []
    for j, subject in enumerate(subjects):
        for scenario in (SCENARIOS[1], SCENARIOS[6]):
            seed = 100 * j + scenario.number
            u = scenario_settings(subject, scenario)
            rater = TrialTherapist(subject, VirtualTherapist(profile, _rng(seed, 1)),
                                   _rng(seed, 2))
            direct.append(run_loop(VirtualLokomat(subject, u, seed=seed), rater, make(), u,
                                   cap=CAP, subject=subject.code, scenario=scenario.number,
                                   body=chart_body(subject)))
    assert to_records(direct) == to_records(trials)
    assert table7(to_records(direct)) == table7(to_records(trials))
