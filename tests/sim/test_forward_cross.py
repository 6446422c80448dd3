"""The cross-term forward model (issue 9, round 6b): fit, sensitivity, storage, drop-in use."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np

from gaitloop.core.control import StepContext
from gaitloop.core.forward import ForwardRecommender, fit_forward
from gaitloop.core.forward_cross import (
    PAIRS,
    ForwardCrossModel,
    fit_forward_cross,
    forward_from_dict,
    pair_products,
)
from gaitloop.core.forward_model import ridge_within
from gaitloop.core.model import unique_conditions
from gaitloop.core.settings import normalise
from gaitloop.sim.protocols import SCENARIOS, scenario_settings


def _random_model(rng: np.random.Generator) -> ForwardCrossModel:
    return ForwardCrossModel(rng.uniform(0.3, 0.7, 7), rng.normal(size=(48, 7)),
                             rng.normal(size=(48, 7)), rng.normal(size=(48, len(PAIRS))))


def _study(rng: np.random.Generator, true: ForwardCrossModel, n_subj: int = 12, per: int = 30):
    """Multi-setting deviations around a per-subject centre, subject offsets, small noise."""
    idx = np.repeat(np.arange(n_subj), per)
    centre = rng.uniform(0.3, 0.7, (n_subj, 7))[idx]
    S = np.clip(centre + rng.normal(scale=0.15, size=(idx.size, 7)), 0, 1)
    a = rng.normal(scale=5.0, size=(n_subj, 48))[idx]
    X = a + true.f(S) + 0.002 * rng.normal(size=(idx.size, 48))
    return X, S, idx.astype(str)


def test_pair_products_order() -> None:
    d = np.arange(1.0, 8.0)
    p = pair_products(d)
    assert p.shape == (21,) and PAIRS[0] == (0, 1) and PAIRS[-1] == (5, 6)
    assert p[0] == 2.0 and p[-1] == 42.0
    assert pair_products(np.ones((3, 7))).shape == (3, 21)


def test_fit_recovers_a_map_with_interactions() -> None:
    rng = np.random.default_rng(0)
    true = _random_model(rng)
    X, S, subj = _study(rng, true)
    fit = fit_forward_cross(X, S, subj, l2=1e-5)
    assert fit.r2 > 0.9999
    s0, s1 = S[3], S[200]
    assert np.allclose(fit.f(s1) - fit.f(s0), true.f(s1) - true.f(s0), atol=0.02)
    assert np.allclose(fit.jacobian(s0), true.jacobian(s0), atol=0.05)
    # the quadratic model without cross terms cannot: its anchored predictions are far worse
    quad = fit_forward(X, S, subj, l2=1e-5)
    err_q = np.abs(quad.predict_from(X[3], s0, s1) - (X[3] + true.f(s1) - true.f(s0))).max()
    err_c = np.abs(fit.predict_from(X[3], s0, s1) - (X[3] + true.f(s1) - true.f(s0))).max()
    assert err_c < 0.05 < err_q and quad.r2 < fit.r2


def test_no_interactions_gives_the_quadratic_model() -> None:
    rng = np.random.default_rng(1)
    true = replace(_random_model(rng), C=np.zeros((48, len(PAIRS))))
    X, S, subj = _study(rng, true)
    fit, quad = fit_forward_cross(X, S, subj, l2=1e-5), fit_forward(X, S, subj, l2=1e-5)
    assert np.abs(fit.C).max() < 0.05
    assert np.allclose(fit.f(S[:20]) - fit.f(S[20]), quad.f(S[:20]) - quad.f(S[20]), atol=0.02)


def test_ridge_within_is_the_quadratic_fit_on_its_design() -> None:
    rng = np.random.default_rng(5)
    X, S, subj = _study(rng, _random_model(rng), n_subj=5, per=12)
    quad = fit_forward(X, S, subj, l2=0.7)
    D = S - quad.ref
    B, r2 = ridge_within(np.hstack([D, D * D]), X, subj, np.full(14, 0.7))
    assert np.allclose(B[:7].T, quad.J0) and np.allclose(B[7:].T, quad.Q) and np.isclose(r2, quad.r2)


def test_cross_penalty_shrinks_only_the_cross_terms() -> None:
    rng = np.random.default_rng(2)
    true = _random_model(rng)
    X, S, subj = _study(rng, true)
    free, tied = fit_forward_cross(X, S, subj, l2=1e-5), fit_forward_cross(X, S, subj, l2=1e-5,
                                                                          l2_cross=1e4)
    assert np.abs(tied.C).max() < 0.1 * np.abs(free.C).max()
    assert tied.l2_cross == 1e4 and free.l2_cross == 1e-5


def test_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(3)
    m = _random_model(rng)
    s = rng.uniform(0, 1, 7)
    h = 1e-6
    fd = np.stack([(m.f(s + h * e) - m.f(s - h * e)) / (2 * h) for e in np.eye(7)], axis=1)
    assert m.jacobian(s).shape == (48, 7)
    assert np.allclose(m.jacobian(s), fd, atol=1e-6)


def test_round_trip_and_dispatch() -> None:
    rng = np.random.default_rng(4)
    m = replace(_random_model(rng), l2=0.5, l2_cross=3.0, r2=0.8)
    back = forward_from_dict(json.loads(json.dumps(m.to_dict())))
    assert isinstance(back, ForwardCrossModel)
    assert back.l2 == 0.5 and back.l2_cross == 3.0 and back.r2 == 0.8
    for a, b in ((back.ref, m.ref), (back.J0, m.J0), (back.Q, m.Q), (back.C, m.C)):
        assert np.array_equal(a, b)
    s = rng.uniform(0, 1, 7)
    assert np.array_equal(back.f(s), m.f(s))
    quad = fit_forward(rng.normal(size=(40, 48)), rng.uniform(0, 1, (40, 7)),
                       np.repeat(["a", "b"], 20))
    again = forward_from_dict(json.loads(json.dumps(quad.to_dict())))
    assert type(again) is type(quad) and np.array_equal(again.J0, quad.J0)


def test_strategy_uses_it_unchanged(trained) -> None:
    study, ds, model = trained
    rows = unique_conditions(ds)
    X = model.scale(ds.features)[rows].reshape(rows.size, -1)
    cross = fit_forward_cross(X, normalise(ds.settings[rows]), ds.subject[rows])
    m2 = replace(model, forward=replace(model.forward, forward=cross))
    u = scenario_settings(study.subjects[0], SCENARIOS[0])
    rec = ForwardRecommender(m2, ensemble=False).recommend(
        StepContext(features=ds.features[0], settings=u))
    assert rec.strategy == "forward"
    assert rec.stop or rec.setting is not None
