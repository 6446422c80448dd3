"""Per-subject adaptation of the forward strategy from the trial's ratings and visits."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gaitloop.core.control import StepContext, Visit
from gaitloop.core.forward import ForwardBundle, ForwardConfig, ForwardRecommender
from gaitloop.core.forward.adapt import rating_residuals, subject_offsets
from gaitloop.core.forward.ipg import fit_ipg
from gaitloop.core.forward.utility import gains
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.sim.protocols import SCENARIOS, scenario_settings
from gaitloop.sim.therapist import VirtualTherapist, sample_raters
from gaitloop.sim.trials import run_trial


class _Spy:
    """Records every context and stops after ``n`` steps (a fixed one-step proposal)."""

    name = "spy"

    def __init__(self, n: int) -> None:
        self.n, self.seen = n, []

    def recommend(self, ctx):
        from gaitloop.core.control import step_recommendation

        self.seen.append(ctx)
        if len(self.seen) > self.n:
            return step_recommendation(ctx, None, 0, strategy=self.name)
        d = 1 if len(self.seen) % 2 else -1
        return step_recommendation(ctx, "hip_rom", d, fallbacks=[("hip_rom", -d)], strategy=self.name)


def test_the_trial_history_reaches_the_strategy(trained) -> None:
    study = trained[0]
    s = study.subjects[0]
    th = VirtualTherapist(sample_raters(1, np.random.default_rng(0))[0], np.random.default_rng(1))
    spy = _Spy(3)
    res = run_trial(s, SCENARIOS[1], spy, th, seed=5, cap=10)
    assert len(spy.seen) == 4
    for i, ctx in enumerate(spy.seen):
        assert np.array_equal(ctx.ratings, res.steps[i].ratings)
        assert len(ctx.history) == i
        for j, v in enumerate(ctx.history):
            assert np.allclose(v.settings, res.steps[j].settings)
            assert np.array_equal(v.ratings, res.steps[j].ratings)
            assert v.features.shape == (4, 12)
            assert np.allclose(v.features, spy.seen[j].features)


def test_a_phase_rated_3_is_not_chased() -> None:
    r_now = np.array([2.0, 2.0, 2.0, 2.0])
    # candidate 0 raises only phase 0 (already rated 3); candidate 1 raises phase 3 (rated 2)
    r_c = np.array([[3.0, 2.0, 2.0, 2.0], [2.0, 2.0, 2.0, 2.6]])
    cfg = ForwardConfig()
    done = np.array([True, False, False, False])
    g = gains(r_now, r_c, cfg, 2.5, done, np.zeros(4))
    assert g[0] == 0.0 and g[1] > 0.5
    # a predicted drop of a phase rated 3 is paid for
    g2 = gains(r_now, np.array([[1.5, 2.0, 2.0, 2.3]]), cfg, 2.5, done, np.zeros(4))
    assert g2[0] == pytest.approx(0.3 - cfg.keep_weight * 0.5)
    # without ratings the population utility counts phase 0's rise
    assert gains(r_now, r_c, cfg, 2.5, None, np.zeros(4))[0] > 0.4


def test_offsets_follow_the_observed_ratings() -> None:
    assert np.allclose(rating_residuals(np.array([1.0, 2.0, 3.2, 2.9]), np.array([2, 2, 3, 1]), 3),
                       [0.5, 0.0, 0.0, -1.4])
    ctx = StepContext(features=np.zeros((4, 12)), settings=np.zeros(7), ratings=np.array([3, 3, 3, 1]),
                      history=(Visit(np.zeros(7), np.array([3, 3, 3, 1]), np.zeros((4, 12))),))
    b = subject_offsets(ctx, lambda f: np.array([2.0, 3.0, 2.6, 2.0]), 3, prior=2.0)
    assert np.allclose(b, [0.5 * 2 / 4, 0.0, 0.0, -0.5 * 2 / 4])


def _visit_ctx(study, ds, ratings_then, ratings_now):
    s = study.subjects[0]
    a = scenario_settings(s, SCENARIOS[0])
    b = a.copy()
    b[SETTING_KEYS.index("knee_rom")] += 6.0
    hist = (Visit(a, np.array(ratings_then), ds.features[0]),)
    return a, b, StepContext(features=ds.features[1], settings=b, ratings=np.array(ratings_now),
                             history=hist)


def test_a_move_is_never_undone_with_or_without_ratings(trained) -> None:
    """The last move was A → B (knee ROM +6°); B → A is never proposed, whatever the ratings say,
    by the main model or any ensemble member (no member votes for it either)."""
    study, ds, model = trained
    a, _, ctx = _visit_ctx(study, ds, [2, 2, 2, 2], [2, 1, 2, 1])
    for c in (ctx, replace(ctx, ratings=None), replace(ctx, history=(replace(ctx.history[0], ratings=None),))):
        rec = ForwardRecommender(model).recommend(c)
        assert rec.stop or not np.allclose(rec.proposed, a)
        r = ForwardRecommender(model)
        est = r.estimate(c)
        assert all(not np.allclose(k.proposed, a) for k in est.cands)


def test_forward_trials_have_no_aba_move(trained) -> None:
    from gaitloop.sim.steadiness import has_abab

    study, _, model = trained
    rec = ForwardRecommender(model, ensemble=False)
    for i in range(3):
        th = VirtualTherapist(sample_raters(1, np.random.default_rng(i))[0], np.random.default_rng(30 + i))
        res = run_trial(study.subjects[i % len(study.subjects)], SCENARIOS[i + 3], rec, th, seed=40 + i, cap=10)
        assert not has_abab(res)


def test_stop_when_the_therapist_rated_all_four_3(trained) -> None:
    study, ds, model = trained
    _, _, ctx = _visit_ctx(study, ds, [2, 2, 2, 2], [3, 3, 3, 3])
    rec = ForwardRecommender(model).recommend(ctx)
    assert rec.stop and rec.reason == "rated_physiological"
    # one phase below 3: no stop (the search goes on while the ratings say "not yet")
    _, _, worse = _visit_ctx(study, ds, [3, 3, 3, 3], [3, 3, 3, 2])
    assert not ForwardRecommender(model).recommend(worse).stop


def test_a_context_without_ratings_or_history_works(trained) -> None:
    study, ds, model = trained
    u = scenario_settings(study.subjects[0], SCENARIOS[3])
    rec = ForwardRecommender(model).recommend(StepContext(features=ds.features[3], settings=u))
    assert rec.strategy == "forward" and rec.confidence is not None
    assert rec.stop == (rec.setting is None)


def test_ipg_estimate_fit_and_storage(trained) -> None:
    import json

    rng = np.random.default_rng(3)
    X, S = rng.normal(size=(300, 48)), rng.uniform(0.2, 0.8, size=(300, 7))
    P = np.clip(0.5 + 0.1 * X[:, :7] + 0.5 * (S - 0.5), 0, 1)
    ipg = fit_ipg(X, S, P, l2=1e-3)
    assert np.abs(np.array([ipg.predict(X[i], S[i]) for i in range(300)]) - P).max() < 0.02
    _, _, model = trained
    d = json.loads(json.dumps(model.forward.to_dict()))
    assert "ipg" in d and all("ipg" in m for m in d["members"])
    back = ForwardBundle.from_dict(d)
    assert np.allclose(back.ipg.B, model.forward.ipg.B)
