"""Round 9 (issue 9): the posterior-expected ratings gain as the step towards the IPG
(``ForwardConfig.aim = "rating"``), and the rater-bias nuisance of the IPG posterior."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gaitloop.core.control import StepContext, Visit
from gaitloop.core.forward import ForwardConfig, ForwardRecommender
from gaitloop.core.forward_expected import (
    expected_rating_step,
    expected_rating_sums,
    posterior_samples,
)
from gaitloop.core.ipg_posterior import RatingLikelihood, posterior_ipg
from gaitloop.core.settings import SETTING_KEYS, SETTING_STEPS
from gaitloop.sim.protocols import SCENARIOS, scenario_settings
from gaitloop.sim.therapist import VirtualTherapist, sample_raters
from gaitloop.sim.trials import run_trial

from .test_ipg_posterior import MID, TRUE

# setting 5 (orthosis speed) is invisible to every phase, setting 0 (hip ROM) clearly visible
BLIND = RatingLikelihood(A=np.array([[0.6, 0.1, 0.1, 0.1, 0.1, 0.0, 0.1]] * 4),
                         theta=np.full(4, -3.0), delta=np.full(4, 2.5))


def _cand(current: np.ndarray, k: int, d: int, n: int = 1) -> tuple:
    u = current.copy()
    u[k] += d * n * SETTING_STEPS[k]
    return (k, d, n, u)


def test_without_visits_the_draws_are_the_prior_with_equal_weights() -> None:
    q, w = posterior_samples(TRUE, MID, 0.5, [])
    assert q.shape == (256, 7) and np.allclose(w, 1 / 256)
    assert np.allclose(q.mean(0), MID / SETTING_STEPS, atol=0.1)
    assert np.allclose(q.std(0), 0.5, atol=0.08)
    with pytest.raises(ValueError):
        posterior_samples(TRUE, MID, 0.0, [])


def test_ratings_move_the_posterior_towards_where_the_gait_was_rated_physiological() -> None:
    seen = MID + SETTING_STEPS  # rated all 3 one grid step above the prior mean, five times
    q, w = posterior_samples(TRUE, MID, 1.0, [(seen, np.array([3, 3, 3, 3]))] * 5)
    assert np.isclose(w.sum(), 1.0) and w.max() < 0.5
    moved = w @ q - MID / SETTING_STEPS
    assert np.all(moved > 0.1)  # every setting, towards the visited point
    # and rated all 1 there: away from it
    q, w = posterior_samples(TRUE, MID, 1.0, [(seen, np.array([1, 1, 1, 1]))] * 5)
    assert (w @ q - MID / SETTING_STEPS).mean() < -0.1


def test_the_expected_sum_is_highest_at_a_known_ipg_and_falls_with_the_deviation() -> None:
    q, w = (MID / SETTING_STEPS)[None, :], np.ones(1)
    rows = np.stack([MID + k * SETTING_STEPS * np.eye(7)[0] for k in range(4)])
    e = expected_rating_sums(TRUE, q, w, rows)
    assert np.all(np.diff(e) < 0) and 4 < e[-1] < e[0] < 12


def test_the_step_goes_where_the_ratings_can_see_it() -> None:
    ipg = MID.copy()
    current = ipg.copy()
    current[0] += 1 * SETTING_STEPS[0]  # hip ROM one step off (visible)
    current[5] += 3 * SETTING_STEPS[5]  # orthosis speed three steps off (invisible)
    cands = [_cand(current, k, d) for k in (0, 5) for d in (1, -1)]
    best, gains = expected_rating_step(BLIND, ipg, 0.3, [], current, cands)
    assert best is cands[1]  # hip ROM down, not the larger gap
    assert gains.shape == (4,) and abs(gains[2]) < 1e-9 and abs(gains[3]) < 1e-9
    # at the IPG nothing gains; nothing to choose from: no step either
    at = [_cand(ipg, k, d) for k in range(7) for d in (1, -1)]
    assert expected_rating_step(BLIND, ipg, 0.3, [], ipg, at)[0] is None
    assert expected_rating_step(BLIND, ipg, 0.3, [], ipg, [])[0] is None
    # an unsure direction (wide prior around the current value) earns less than a sure one
    sure = expected_rating_step(BLIND, ipg, 0.3, [], current, cands)[1][1]
    unsure = expected_rating_step(BLIND, current, 2.0, [], current, cands)[1][1]
    assert unsure < sure


def test_the_rater_bias_nuisance_absorbs_a_strict_rater() -> None:
    prior = MID.copy()
    strict = [(MID + o * SETTING_STEPS, np.array([2, 2, 2, 2])) for o in (0, 1)] * 6
    plain = posterior_ipg(TRUE, prior, 1.0, strict)
    biased = posterior_ipg(TRUE, prior, 1.0, strict, bias_sd=2.0)
    # 2s everywhere read as "far from the IPG" without it; with it mostly as a strict rater
    assert np.abs(plain - prior).sum() > 0.5 * SETTING_STEPS.min()
    assert np.abs(biased - prior).sum() < 0.5 * np.abs(plain - prior).sum()
    # a vanishing bias sd is the plain posterior (an sd far below 0.01 is ill-conditioned)
    small = posterior_ipg(TRUE, prior, 1.0, strict, bias_sd=0.01)
    assert np.abs((small - plain) / SETTING_STEPS).max() < 0.01
    with pytest.raises(ValueError):
        posterior_ipg(TRUE, prior, 1.0, strict, bias_sd=0.0)


def _ctx(study, ds):
    u = scenario_settings(study.subjects[0], SCENARIOS[0])
    hist = (Visit(u, np.array([2, 2, 2, 2]), ds.features[0]),)
    return StepContext(features=ds.features[1], settings=u, ratings=np.array([2, 1, 2, 2]), history=hist)


def test_the_rating_aim_in_the_strategy(trained) -> None:
    study, ds, model = trained
    ctx = _ctx(study, ds)
    base = replace(model.forward.config, aim="rating")
    rec = ForwardRecommender(model, base, ensemble=True).recommend(ctx)
    assert not rec.stop and rec.setting in SETTING_KEYS and rec.strategy == "forward"
    assert 0.0 <= rec.confidence <= 1.0
    # nothing gains enough: "rules" is the strategy without a target, "stop" stops
    never = replace(base, aim_min_gain=1e9)
    rules = ForwardRecommender(model, never, ensemble=False).recommend(ctx)
    untargeted = ForwardRecommender(model, replace(model.forward.config, target=False),
                                    ensemble=False).recommend(ctx)
    assert (rules.setting, rules.direction, rules.stop) == (untargeted.setting, untargeted.direction,
                                                           untargeted.stop)
    stop = ForwardRecommender(model, replace(never, aim_fallback="stop"), ensemble=False).recommend(ctx)
    assert stop.stop and stop.reason == "converged"
    # without the bundle's likelihood the aim is the gap, as before round 9
    bare = replace(model, forward=replace(model.forward, posterior=None))
    a = ForwardRecommender(bare, base, ensemble=False).recommend(ctx)
    b = ForwardRecommender(bare, replace(base, aim="gap"), ensemble=False).recommend(ctx)
    assert (a.setting, a.direction) == (b.setting, b.direction)
    # aim_near: the rating rule only once every estimated gap is below it, the gap rule before
    def pick(cfg):
        r = ForwardRecommender(model, cfg, ensemble=False).recommend(ctx)
        return r.setting, r.direction, r.stop, r.proposed.tolist()
    assert pick(base) != pick(replace(base, aim="gap"))  # so the two identities below say something
    assert pick(replace(base, aim_near=1e9)) == pick(base)
    assert pick(replace(base, aim_near=1e-9)) == pick(replace(base, aim="gap"))
    with pytest.raises(ValueError):
        ForwardRecommender(model, replace(base, aim="nearest"), ensemble=False).recommend(ctx)
    with pytest.raises(ValueError):
        ForwardRecommender(model, replace(base, aim_fallback="wait"), ensemble=False).recommend(ctx)


def test_the_aim_round_trips_and_defaults_to_the_gap(trained) -> None:
    _, _, model = trained
    cfg = ForwardConfig.from_dict(replace(model.forward.config, aim="rating", aim_sd=0.4,
                                          aim_fallback="stop").to_dict())
    assert (cfg.aim, cfg.aim_sd, cfg.aim_fallback) == ("rating", 0.4, "stop")
    assert ForwardConfig().aim == "gap" and ForwardConfig.from_dict({}).aim_fallback == "rules"


def test_a_trial_runs_with_the_rating_aim(trained) -> None:
    study, _, model = trained
    rec = ForwardRecommender(model, replace(model.forward.config, aim="rating"), ensemble=False)
    th = VirtualTherapist(sample_raters(1, np.random.default_rng(3))[0], np.random.default_rng(4))
    res = run_trial(study.subjects[1], SCENARIOS[2], rec, th, seed=5, cap=6)
    assert len(res.steps) >= 2
    for a, b in zip(res.steps[:-1], res.steps[1:], strict=True):
        changed = np.flatnonzero(~np.isclose(a.settings, b.settings))
        assert changed.size == 1 and SETTING_KEYS[changed[0]] == a.setting
