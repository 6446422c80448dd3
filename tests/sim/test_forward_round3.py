"""Round 3 of the forward strategy (issue 9): the ratings-based correction of the IPG estimate,
"unsure" stops handed to the clinician, and the ground-truth shares beside the ratings ones."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from gaitloop.core.control import StepContext, Visit
from gaitloop.core.forward import ForwardRecommender
from gaitloop.core.forward_adapt import estimate_bounds
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.sim.protocols import SCENARIOS, scenario_settings
from gaitloop.sim.trials import TrialResult, TrialStep, summarise

K = SETTING_KEYS.index("knee_rom")


def _ctx(path, ratings):
    """A context walking the settings ``path`` (last = current) with those ratings sums' shapes."""
    visits = tuple(Visit(np.asarray(u, float), np.asarray(r), None) for u, r in zip(path[:-1], ratings[:-1]))
    return StepContext(features=np.zeros((4, 12)), settings=np.asarray(path[-1], float),
                       ratings=np.asarray(ratings[-1]), history=visits)


def test_a_step_that_lowered_the_ratings_bounds_the_estimate_where_it_started() -> None:
    a = np.full(7, 10.0)
    b = a.copy()
    b[K] += 6.0
    ctx = _ctx([a, b], [[2, 2, 2, 2], [2, 1, 2, 1]])
    lo, hi = estimate_bounds(ctx, 1)
    assert hi[K] == a[K] and np.isneginf(lo[K])
    assert np.all(np.isinf(np.delete(lo, K))) and np.all(np.isinf(np.delete(hi, K)))
    assert np.all(np.isinf(estimate_bounds(ctx, 3)[1]))  # a drop of 2 is below drop = 3
    assert np.all(np.isinf(estimate_bounds(ctx, 0)[1]))  # off
    # a rise with rise = 1 accepts the move: the IPG of knee ROM is at least b
    up = _ctx([a, b], [[2, 2, 2, 2], [3, 2, 2, 2]])
    lo, hi = estimate_bounds(up, 1, rise=1)
    assert lo[K] == b[K] and np.isposinf(hi[K])
    assert np.all(np.isinf(estimate_bounds(up, 1, rise=0)[0]))
    # going back to a (a revert) is no evidence, and later evidence about a setting replaces older
    back = _ctx([a, b, a], [[2, 2, 2, 2], [2, 1, 2, 1], [1, 1, 1, 1]])
    assert estimate_bounds(back, 1)[1][K] == a[K]
    c = b.copy()
    c[K] += 6.0
    later = _ctx([a, b, c], [[2, 2, 2, 2], [2, 1, 2, 1], [3, 3, 3, 2]])
    lo, hi = estimate_bounds(later, 1, rise=1)
    assert lo[K] == c[K] and np.isposinf(hi[K])


def test_the_bounded_estimate_is_not_chased_past_a_step_that_made_it_worse(trained) -> None:
    study, ds, model = trained
    a = scenario_settings(study.subjects[0], SCENARIOS[0])
    cfg = replace(model.forward.config, correct_drop=1, revert_drop=0)
    # walk one knee-ROM step in the direction the estimate wants, then observe a drop
    first = ForwardRecommender(model, replace(cfg, correct_drop=0)).recommend(
        StepContext(features=ds.features[0], settings=a, ratings=np.array([2, 2, 2, 2])))
    assert not first.stop
    k = SETTING_KEYS.index(first.setting)
    ctx = StepContext(features=ds.features[1], settings=first.proposed, ratings=np.array([1, 1, 2, 1]),
                      history=(Visit(a, np.array([2, 2, 2, 2]), ds.features[0]),))
    lo, hi = estimate_bounds(ctx, 1)
    assert (hi[k] if first.direction > 0 else lo[k]) == a[k]
    for rec in (ForwardRecommender(model, cfg).recommend(ctx),
                ForwardRecommender(model, cfg, ensemble=False).recommend(ctx)):
        # the same setting does not move further in the direction that made it worse
        assert rec.stop or not (rec.setting == first.setting and rec.direction == first.direction)


def test_unsure_steps_become_a_stop_with_reason_when_asked(trained) -> None:
    study, ds, model = trained
    u = scenario_settings(study.subjects[0], SCENARIOS[2])
    ctx = StepContext(features=ds.features[2], settings=u, ratings=np.array([2, 2, 1, 2]))
    base = replace(model.forward.config, unsure_below=1.01)  # every step counts as unsure
    plain = ForwardRecommender(model, base).recommend(ctx)
    assert not plain.stop and plain.unsure
    stop = ForwardRecommender(model, replace(base, unsure_stop="all")).recommend(ctx)
    assert stop.stop and stop.reason == "unsure" and stop.unsure and stop.confidence == plain.confidence
    assert stop.to_dict()["reason"] == "unsure"
    # nothing is unsure below a threshold of 0: the same step as without the option
    sure = ForwardRecommender(model, replace(base, unsure_below=0.0, unsure_stop="all")).recommend(ctx)
    assert not sure.stop and np.allclose(sure.proposed, plain.proposed)
    # without the IPG target every step is a local-search step: "local" stops too
    local = ForwardRecommender(model, replace(base, unsure_stop="local", target=False)).recommend(ctx)
    assert local.stop and local.reason == "unsure"


def test_ground_truth_shares_are_reported_beside_the_ratings_ones() -> None:
    def step(i, total, gt):
        return TrialStep(i, np.zeros(7), np.array([total, 0, 0, 0]), False, gt)

    # ratings sum 4 → 5 → 5 → 3; ground truth 3.0 → 3.5 → 2.0 → 2.0
    t = TrialResult("S", 1, "x", [step(0, 4, 3.0), step(1, 5, 3.5), step(2, 5, 2.0), step(3, 3, 2.0)])
    m = summarise([t])
    assert m["improved"] == 100.0 / 3 and m["not_degraded"] == 200.0 / 3
    assert m["improved_gt"] == 100.0 / 3 and m["not_degraded_gt"] == 200.0 / 3
    t.steps[1].ground_truth = 2.5  # now every step lowers or keeps the ground truth
    assert summarise([t])["not_degraded_gt"] == 100.0


def test_walk_back_to_the_best_rated_visit_when_clearly_worse(trained) -> None:
    from gaitloop.core.forward_adapt import best_visit

    study, ds, model = trained
    a = scenario_settings(study.subjects[0], SCENARIOS[0])
    b, c = a.copy(), a.copy()
    b[K] += 3.0
    c[K] += 3.0
    c[SETTING_KEYS.index("hip_rom")] += 6.0  # two settings away from a, one from b
    hist = (Visit(a, np.array([2, 2, 2, 2]), ds.features[0]), Visit(b, np.array([3, 3, 2, 3]), ds.features[1]))
    ctx = StepContext(features=ds.features[2], settings=c, ratings=np.array([2, 2, 2, 2]), history=hist)
    assert np.allclose(best_visit(ctx, 2), b)
    assert best_visit(ctx, 4) is None and best_visit(ctx, 0) is None
    rec = ForwardRecommender(model, replace(model.forward.config, return_drop=2)).recommend(ctx)
    # back to b (visited, so only the walk-back may propose it): hip ROM −6 in one adaptation
    assert not rec.stop and rec.setting == "hip_rom" and rec.direction == -1 and np.allclose(rec.proposed, b)
    off = ForwardRecommender(model, replace(model.forward.config, return_drop=0)).recommend(ctx)
    assert off.stop or not np.allclose(off.proposed, b)
