"""The ratings-vs-deviation likelihood and the per-trial IPG posterior of the forward strategy."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import gaitloop.core.forward.recommender as recommender_mod
from gaitloop.core.control import StepContext, Visit
from gaitloop.core.forward import ForwardBundle, ForwardConfig, ForwardRecommender
from gaitloop.core.forward.posterior import (
    RatingLikelihood,
    fit_rating_likelihood,
    posterior_ipg,
    rated_visits,
)
from gaitloop.core.settings import SETTING_HI, SETTING_KEYS, SETTING_LO, SETTING_STEPS
from gaitloop.sim.protocols import SCENARIOS, scenario_settings
from gaitloop.sim.therapist import VirtualTherapist, sample_raters
from gaitloop.sim.trials import run_trial

TRUE = RatingLikelihood(
    A=np.array([[0.3, 0.2, 0.05, 0.1, 0.2, 0.05, 0.15],
                [0.2, 0.3, 0.1, 0.05, 0.25, 0.1, 0.2],
                [0.35, 0.2, 0.1, 0.05, 0.2, 0.1, 0.1],
                [0.25, 0.2, 0.2, 0.05, 0.1, 0.02, 0.05]]),
    theta=np.array([-2.5, -3.5, -3.0, -3.0]),
    delta=np.array([2.3, 3.0, 3.0, 2.7]),
)
MID = (SETTING_LO + SETTING_HI) / 2


def _sample(lik: RatingLikelihood, settings: np.ndarray, ipg: np.ndarray,
            rng: np.random.Generator) -> np.ndarray:
    """Ratings (n, 4) drawn from ``lik`` at physical settings (n, 7) of a subject with IPG (7,)."""
    p = lik.probabilities((settings - ipg) / SETTING_STEPS)  # (n, 4, 3)
    u = rng.random(p.shape[:2])[..., None]
    return 1 + (u > np.cumsum(p, axis=-1)).sum(axis=-1)


def test_the_fit_recovers_a_known_ordinal_model() -> None:
    rng = np.random.default_rng(0)
    n = 6000
    ipg = MID + rng.integers(-3, 4, (n, 7)) * SETTING_STEPS  # many subjects
    s = ipg + rng.uniform(-4, 4, (n, 7)) * SETTING_STEPS
    r = _sample(TRUE, s, ipg, rng)
    fit = fit_rating_likelihood(s, ipg, r)
    assert np.all(fit.A >= 0)
    assert np.abs(fit.A - TRUE.A).max() < 0.05
    assert np.abs(fit.theta - TRUE.theta).max() < 0.3
    assert np.abs(fit.delta - TRUE.delta).max() < 0.3
    # the true parameters are no better on the data than the MLE (it is the maximum)
    assert fit.log_likelihood((s - ipg) / SETTING_STEPS, r) >= TRUE.log_likelihood(
        (s - ipg) / SETTING_STEPS, r) - 1e-6
    p = fit.probabilities(np.zeros((1, 7)))
    assert np.allclose(p.sum(axis=-1), 1.0) and np.all(p > 0)


def test_the_posterior_moves_a_biased_prior_towards_the_true_ipg() -> None:
    rng = np.random.default_rng(1)
    errs_prior, errs_post = [], []
    for _ in range(20):
        ipg = MID + rng.integers(-2, 3, 7) * SETTING_STEPS
        prior = ipg + rng.choice([-1.0, 1.0], 7) * SETTING_STEPS  # one grid step off everywhere
        # a trial's visits: near the prior estimate, a few settings off by 1–2 steps
        s = prior + rng.integers(-2, 3, (15, 7)) * SETTING_STEPS
        r = _sample(TRUE, s, ipg, rng)
        post = posterior_ipg(TRUE, prior, 1.0, list(zip(s, r, strict=True)))
        assert np.all(post >= SETTING_LO - 1e-9) and np.all(post <= SETTING_HI + 1e-9)
        errs_prior.append(np.abs(prior - ipg) / SETTING_STEPS)
        errs_post.append(np.abs(post - ipg) / SETTING_STEPS)
    assert np.mean(errs_post) < 0.85 * np.mean(errs_prior)
    # without ratings the MAP is the prior mean
    assert np.allclose(posterior_ipg(TRUE, prior, 1.0, []), prior)
    # a very tight prior keeps it there
    tight = posterior_ipg(TRUE, prior, 1e-3, list(zip(s, r, strict=True)))
    assert np.abs(tight - prior).max() / SETTING_STEPS.min() < 0.05


def test_rated_visits_read_the_history_and_the_current_walk() -> None:
    a, b = MID.copy(), MID + SETTING_STEPS
    ctx = StepContext(features=np.zeros((4, 12)), settings=b, ratings=np.array([3, 2, 2, 1]),
                      history=(Visit(a, np.array([1, 1, 2, 2])), Visit(a, None)))
    v = rated_visits(ctx)
    assert len(v) == 2 and np.allclose(v[0][0], a) and np.allclose(v[1][0], b)
    assert v[1][1].tolist() == [3, 2, 2, 1]
    assert rated_visits(replace(ctx, ratings=None, history=())) == []


def test_the_likelihood_is_stored_in_the_bundle(trained) -> None:
    _, _, model = trained
    b = model.forward
    assert np.all(b.posterior.A >= 0) and b.posterior.A.shape == (4, 7)
    again = ForwardBundle.from_dict(b.to_dict())
    for f in ("A", "theta", "delta"):
        assert np.array_equal(getattr(again.posterior, f), getattr(b.posterior, f))
    assert again.posterior.nll == b.posterior.nll
    assert ForwardConfig().posterior_sd == 0.5 and ForwardConfig.from_dict({}).posterior_sd == 0.5


def _trials(study, model, cfg, n=3):
    rec = ForwardRecommender(model, cfg, ensemble=False)
    out = []
    for i in range(n):
        th = VirtualTherapist(sample_raters(1, np.random.default_rng(i))[0], np.random.default_rng(10 + i))
        res = run_trial(study.subjects[i % len(study.subjects)], SCENARIOS[i], rec, th, seed=20 + i, cap=8)
        out.append([(s.settings.tolist(), s.ratings.tolist(), s.setting) for s in res.steps])
    return out


def test_the_strategy_steps_to_the_posterior(trained, monkeypatch) -> None:
    study, ds, model = trained
    u = scenario_settings(study.subjects[0], SCENARIOS[0])
    k = SETTING_KEYS.index("speed")
    aim = u.copy()
    aim[k] = np.clip(u[k] + 2 * SETTING_STEPS[k], SETTING_LO[k], SETTING_HI[k])
    seen = []

    def fake(lik, prior, sd, visits):
        seen.append((sd, len(visits)))
        return aim.copy()

    monkeypatch.setattr(recommender_mod, "posterior_ipg", fake)
    hist = (Visit(u, np.array([2, 2, 2, 2]), ds.features[0]),)
    ctx = StepContext(features=ds.features[1], settings=u, ratings=np.array([2, 1, 2, 2]), history=hist)
    cfg = replace(model.forward.config, posterior_sd=0.7)
    rec = ForwardRecommender(model, cfg, ensemble=False).recommend(ctx)
    assert seen and seen[0] == (0.7, 2)
    assert not rec.stop and rec.setting == "speed" and rec.direction == 1
    # without ratings the posterior is not consulted
    seen.clear()
    ForwardRecommender(model, cfg, ensemble=False).recommend(replace(ctx, ratings=None, history=()))
    assert not seen


def test_a_trial_runs(trained) -> None:
    study, _, model = trained
    for steps in _trials(study, model, model.forward.config, n=2):
        assert len(steps) >= 1
