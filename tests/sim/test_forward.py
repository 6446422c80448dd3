"""The forward-sensitivity strategy: forward fit, constraints, confidence, storage."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gaitloop.core.control import StepContext
from gaitloop.core.forward import ForwardRecommender, fit_forward
from gaitloop.core.model import TrainedModel
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.sim.protocols import SCENARIOS, scenario_settings


def test_fit_forward_recovers_a_linear_map_with_subject_effects() -> None:
    rng = np.random.default_rng(0)
    J = rng.normal(size=(48, 7))
    S = rng.uniform(0, 1, size=(200, 7))
    subj = np.repeat(np.arange(10), 20).astype(str)
    a = rng.normal(scale=5.0, size=(10, 48))[np.repeat(np.arange(10), 20)]
    X = a + S @ J.T + 0.01 * rng.normal(size=(200, 48))
    f = fit_forward(X, S, subj, l2=1e-4)
    assert np.allclose(f.jacobian(S[0]), J, atol=0.05)
    assert f.r2 > 0.99


def _ctx(study, ds, scenario=1, **kw):
    s = study.subjects[0]
    u = scenario_settings(s, SCENARIOS[scenario - 1])
    return StepContext(features=ds.features[0], settings=u, **kw)


def test_forward_recommends_with_confidence(trained) -> None:
    study, ds, model = trained
    rec = ForwardRecommender(model).recommend(_ctx(study, ds))
    assert rec.strategy == "forward"
    assert rec.confidence is not None and 0.0 <= rec.confidence <= 1.0
    assert rec.unsure == (rec.confidence < model.forward.config.unsure_below)
    d = rec.to_dict()
    assert {"confidence", "unsure", "strategy"} <= set(d)
    json.dumps(d)
    if not rec.stop:  # one setting changes, by whole grid steps
        changed = np.flatnonzero(~np.isclose(rec.proposed, rec.current))
        assert changed.tolist() == [SETTING_KEYS.index(rec.setting)]


def test_forward_respects_locks_and_bounds(trained) -> None:
    study, ds, model = trained
    u = scenario_settings(study.subjects[0], SCENARIOS[0])
    locked = frozenset(k for k in SETTING_KEYS if k != "knee_rom")
    bounds = {"knee_rom": (u[2], u[2] + 3.0)}
    rec = ForwardRecommender(model).recommend(_ctx(study, ds, locked=locked, bounds=bounds))
    assert rec.stop or (rec.setting == "knee_rom" and u[2] <= rec.proposed[2] <= u[2] + 3.0)
    everything = ForwardRecommender(model).recommend(_ctx(study, ds, locked=frozenset(SETTING_KEYS)))
    assert everything.stop and everything.reason in ("blocked", "converged")
    assert np.array_equal(everything.proposed, everything.current)


def test_model_round_trip_and_old_models_load(trained) -> None:
    _, ds, model = trained
    d = json.loads(json.dumps(model.to_dict()))
    back = TrainedModel.from_dict(d)
    assert back.forward is not None and len(back.forward.members) == 3
    ctx = StepContext(features=ds.features[5], settings=ds.settings[5])
    a, b = ForwardRecommender(model).recommend(ctx), ForwardRecommender(back).recommend(ctx)
    assert (a.setting, a.direction, a.confidence) == (b.setting, b.direction, b.confidence)
    d.pop("forward")
    old = TrainedModel.from_dict(d)
    assert old.forward is None and "forward" not in old.to_dict()
    with pytest.raises(ValueError):
        ForwardRecommender(old)


def test_trials_with_forward_carry_paper_and_confidence(trained) -> None:
    from gaitloop.sim.closed_loop import run_study_trials

    _, ds, model = trained
    out = run_study_trials(ds, 1, seed=4, scenarios=[1], cap=3, recommender="forward",
                           model=model)
    assert out["recommender"] == "forward"
    assert set(out["baselines"]) == {"paper", "heuristic", "mean_reversion", "random", "oracle", "oracle_jump"}
    assert out["confidence"]["n"] >= 0 and "high" in out["confidence"] or out["confidence"]["n"] == 0
    assert out["table7"]["overall"]["trials"] == 1
    assert set(out["abab_share"]) == set(out["trials"]) and out["abab_share"]["forward"] == 0.0


def test_space_filling_protocol_varies_several_settings_at_once() -> None:
    from gaitloop.sim.physiology import ipg_settings
    from gaitloop.sim.protocols import space_filling_protocol
    from gaitloop.sim.subjects import sample_subjects

    s = sample_subjects(1, 3)[0]
    a, b = space_filling_protocol(s), space_filling_protocol(s)
    assert len(a) == 32 and np.array_equal(a[0][1], ipg_settings(s))
    assert all(np.array_equal(u, v) for (_, u), (_, v) in zip(a, b, strict=True))
    moved = [int(np.sum(~np.isclose(u, a[0][1]))) for _, u in a[1:]]
    assert np.mean(moved) >= 4  # multi-setting perturbations
    U = np.stack([u for _, u in a])
    assert np.all(U.std(axis=0) > 0)  # every setting varies
