"""Subject covariates in the forward strategy's IPG estimate: height and mass
reach the estimator from the data set, the simulator and the stored subject; the covariate model
is used when they are given and the model without them when they are not."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gaitloop.core.control import StepContext, step_recommendation
from gaitloop.core.dataset import Dataset, DatasetError
from gaitloop.core.forward import ForwardRecommender, train_forward
from gaitloop.core.forward.ipg import IpgModel, fit_ipg
from gaitloop.core.model import Hyperparameters, train_model
from gaitloop.sim.protocols import SCENARIOS, scenario_settings
from gaitloop.sim.subjects import chart_body
from gaitloop.sim.therapist import VirtualTherapist, sample_raters
from gaitloop.sim.trials import run_trial


def _linear_data(seed: int = 0, n: int = 400):
    """Rows whose IPG depends on the features, the settings and (height, mass)."""
    rng = np.random.default_rng(seed)
    X, S = rng.normal(size=(n, 48)), rng.uniform(0.2, 0.8, size=(n, 7))
    body = np.column_stack([rng.normal(1.75, 0.08, n), rng.normal(75.0, 10.0, n)])
    P = 0.5 + 0.02 * X[:, :7] + 0.1 * (S - 0.5) + 0.6 * (body[:, :1] - 1.75) \
        + 0.004 * (body[:, 1:] - 75.0)
    return X, S, np.clip(P, 0, 1), body


def test_the_covariate_estimator_is_used_when_height_and_mass_are_given() -> None:
    X, S, P, body = _linear_data()
    ipg = fit_ipg(X, S, P, l2=0.01, body=body)
    plain = fit_ipg(X, S, P, l2=0.01)
    assert ipg.body is not None and plain.body is None and ipg.body.mu.shape == (57,)
    err_body = np.abs(np.array([ipg.predict(x, s, tuple(b)) for x, s, b in zip(X, S, body, strict=True)]) - P)
    err_plain = np.abs(np.array([ipg.predict(x, s) for x, s in zip(X, S, strict=True)]) - P)
    assert err_body.mean() < 0.2 * err_plain.mean()
    # the fallback without covariates is the estimator fitted without them (not population means)
    for i in range(5):
        assert np.allclose(ipg.predict(X[i], S[i]), plain.predict(X[i], S[i]))
        assert np.allclose(ipg.predict(X[i], S[i], None), plain.predict(X[i], S[i]))
    # a model without a companion ignores a given body
    assert np.allclose(plain.predict(X[0], S[0], (1.9, 90.0)), plain.predict(X[0], S[0]))


def test_the_covariate_estimator_round_trips_and_old_ones_load() -> None:
    X, S, P, body = _linear_data(1, 120)
    ipg = fit_ipg(X, S, P, body=body)
    back = IpgModel.from_dict(ipg.to_dict())
    assert back.body is not None
    assert np.allclose(back.predict(X[0], S[0], (1.8, 80.0)), ipg.predict(X[0], S[0], (1.8, 80.0)))
    old = fit_ipg(X, S, P).to_dict()
    assert "body" not in old and IpgModel.from_dict(old).body is None


def test_the_dataset_carries_anthropometrics_optionally(trained) -> None:
    _, ds, _ = trained
    assert set(ds.anthropometrics) == set(ds.subjects())
    rows = ds.anthropometrics_of_rows()
    assert rows.shape == (len(ds), 2) and np.all(rows[:, 0] < 2.5) and np.all(rows[:, 1] > 30)
    first = ds.subjects()[0]
    sub = ds.subset(ds.subject == first)
    assert set(sub.anthropometrics) == {first}
    bare = Dataset(ds.features, ds.settings, ds.ratings, ds.subject, ds.condition, ds.rater,
                   ds.physiological)
    assert bare.anthropometrics == {} and bare.anthropometrics_of_rows() is None
    partial = replace(bare, anthropometrics={first: ds.anthropometrics[first]})
    assert partial.anthropometrics_of_rows() is None
    with pytest.raises(DatasetError, match="anthropometrics"):
        replace(bare, anthropometrics={first: (1.8, -1.0)})


def test_train_forward_fits_the_covariate_estimator_only_with_anthropometrics(trained) -> None:
    _, ds, model = trained
    assert model.forward.ipg.body is not None
    assert all(m.ipg.body is not None for m in model.forward.members)
    bare = replace(ds, anthropometrics={})
    plain = train_forward(bare, train_model(bare, Hyperparameters(), threads=1), members=1, seed=1)
    assert plain.forward.ipg.body is None and plain.forward.members[0].ipg.body is None


class _SpyIpg:
    """An IPG estimator that records the body it was given (and estimates the current settings)."""

    def __init__(self) -> None:
        self.bodies: list = []
        self.body = object()

    def predict(self, x48, s_norm, body=None):
        self.bodies.append(body)
        return np.asarray(s_norm, float)


@pytest.mark.parametrize(("height", "mass", "seen"), [
    (1.8, 82.0, (1.8, 82.0)),
    (None, 82.0, None),   # one of them unknown → the estimator without covariates
    (None, None, None),
])
def test_the_strategy_passes_the_subject_body_to_the_estimator(trained, height, mass, seen) -> None:
    study, ds, model = trained
    spy = _SpyIpg()
    m = replace(model, forward=replace(model.forward, ipg=spy, members=()))
    rec = ForwardRecommender(m, ensemble=False)
    s = study.subjects[0]
    ctx = StepContext(features=ds.features[0], settings=scenario_settings(s, SCENARIOS[0]),
                      ratings=np.array([2, 2, 2, 2]), height_m=height, mass_kg=mass)
    rec.recommend(ctx)
    assert spy.bodies and all(b == seen for b in spy.bodies)


def test_the_simulator_passes_the_recorded_height_and_mass(trained) -> None:
    study = trained[0]
    s = study.subjects[1]
    seen = []

    class Spy:
        name = "spy"

        def recommend(self, ctx):
            seen.append((ctx.height_m, ctx.mass_kg))
            return step_recommendation(ctx, None, 0, strategy=self.name)

    th = VirtualTherapist(sample_raters(1, np.random.default_rng(0))[0], np.random.default_rng(1))
    run_trial(s, SCENARIOS[0], Spy(), th, seed=3, cap=2)
    assert seen == [chart_body(s)]
    assert abs(seen[0][0] - s.height_m) < 1e-3 and abs(seen[0][1] - s.mass_kg) < 0.1
