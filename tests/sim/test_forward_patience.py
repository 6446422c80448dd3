"""Patience: the forward strategy stops with "no_improvement" after k rated walks in a row that
did not raise the ratings sum above its best so far, and not before."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gaitloop.core.control import StepContext, Visit
from gaitloop.core.forward import ForwardRecommender
from gaitloop.core.forward.adapt import walks_without_improvement
from gaitloop.core.settings import SETTING_KEYS, SETTING_STEPS
from gaitloop.sim.protocols import SCENARIOS, scenario_settings


def _ctx(sums_then, now, ds, u0):
    """A trial whose earlier walks had the ratings sums ``sums_then`` (each a different setting
    of hip ROM) and whose current walk is rated ``now`` (or unrated with None)."""
    k = SETTING_KEYS.index("hip_rom")
    hist = []
    for i, total in enumerate(sums_then):
        u = u0.copy()
        u[k] += (i - len(sums_then)) * SETTING_STEPS[k]
        r = None if total is None else np.array([3, 3, 3, 3]) - _down(12 - total)
        hist.append(Visit(u, r, ds.features[i]))
    ratings = None if now is None else np.array([3, 3, 3, 3]) - _down(12 - now)
    return StepContext(features=ds.features[len(hist)], settings=u0, ratings=ratings, history=tuple(hist))


def _down(n: int) -> np.ndarray:
    """Per-phase deficits (4,) that sum to n (0..8)."""
    d = np.zeros(4, int)
    for i in range(n):
        d[i % 4] += 1
    return d


def test_the_count_of_walks_without_a_new_best() -> None:
    z = np.zeros((4, 12))

    def c(sums):
        hist = tuple(Visit(np.zeros(7), None if t is None else np.array([t - 6, 2, 2, 2]), z)
                     for t in sums[:-1])
        last = sums[-1]
        return StepContext(features=z, settings=np.zeros(7), history=hist,
                           ratings=None if last is None else np.array([last - 6, 2, 2, 2]))

    assert walks_without_improvement(c([8, 9, 9, 8, 9])) == 3
    assert walks_without_improvement(c([8, 9, 10])) == 0
    assert walks_without_improvement(c([9, 8, None, 8])) == 2  # unrated walks do not count
    assert walks_without_improvement(c([None, None])) == 0
    assert walks_without_improvement(c([9])) == 0


@pytest.mark.parametrize("k", [2, 3])
def test_stops_after_exactly_k_non_improving_rated_walks(trained, k) -> None:
    study, ds, model = trained
    u0 = scenario_settings(study.subjects[0], SCENARIOS[2])
    rec = ForwardRecommender(model, replace(model.forward.config, patience=k))
    # best 10 first, then k − 1 walks at 9 or 10: not yet
    before = _ctx([10] + [9] * (k - 2), 9, ds, u0)
    assert walks_without_improvement(before) == k - 1
    assert rec.recommend(before).reason != "no_improvement"
    at = _ctx([10] + [9] * (k - 1), 10, ds, u0)
    assert walks_without_improvement(at) == k
    out = rec.recommend(at)
    assert out.stop and out.setting is None and out.reason == "no_improvement"
    # a new best resets the count; without patience the rule is off
    assert rec.recommend(_ctx([10] + [9] * (k - 1), 11, ds, u0)).reason != "no_improvement"
    off = ForwardRecommender(model, replace(model.forward.config, patience=None))
    assert off.recommend(at).reason != "no_improvement"


def test_all_four_rated_3_stops_first(trained) -> None:
    study, ds, model = trained
    u0 = scenario_settings(study.subjects[0], SCENARIOS[2])
    rec = ForwardRecommender(model, replace(model.forward.config, patience=1))
    out = rec.recommend(_ctx([12], 12, ds, u0))
    assert out.stop and out.reason == "rated_physiological"


def test_without_ratings_patience_is_inert(trained) -> None:
    study, ds, model = trained
    u0 = scenario_settings(study.subjects[0], SCENARIOS[2])
    rec = ForwardRecommender(model, replace(model.forward.config, patience=1))
    assert rec.recommend(_ctx([None, None], None, ds, u0)).reason != "no_improvement"
