"""Table III–V logic on hand-made samples, splits, and a tiny cross-validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaitloop.core.crossval import cross_validate, evaluate_splits
from gaitloop.core.evaluation import (
    aggregate,
    make_splits,
    subject_splits,
    table3,
    table4,
    table5_case,
)
from gaitloop.core.model import Hyperparameters
from gaitloop.core.reward import RewardModel
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.core.steady_state import SteadyStateModel
from gaitloop.core.synthetic import synthetic_study


def _dev(**kw: float) -> np.ndarray:
    d = np.zeros(7)
    for k, v in kw.items():
        d[SETTING_KEYS.index(k)] = v
    return d


def test_table5_at_physiological_settings() -> None:
    assert table5_case(None, 0, _dev()) == ("no_adaptation", "C1")
    assert table5_case("speed", 1, _dev()) == ("no_adaptation", "C3")
    # less than half a grid step away counts as "at" s^ex
    assert table5_case(None, 0, _dev(hip_rom=1.4)) == ("no_adaptation", "C1")


def test_table5_one_deviating_setting() -> None:
    # s^ex − s = +6° hip ROM: the sample is 6° below s^ex, increasing hip ROM is right
    d = _dev(hip_rom=6.0)
    assert table5_case("hip_rom", 1, d) == ("hip_rom", "C1")
    assert table5_case("hip_rom", -1, d) == ("hip_rom", "C2")
    assert table5_case("knee_rom", 1, d) == ("hip_rom", "C3")
    assert table5_case(None, 0, d) == ("hip_rom", "C3")


def test_table5_two_deviating_settings() -> None:
    d = _dev(hip_rom=-12.0, hip_offset=3.0)
    assert table5_case("hip_offset", 1, d) == ("multiple", "C1")
    assert table5_case("hip_rom", -1, d) == ("multiple", "C1")
    assert table5_case("hip_rom", 1, d) == ("multiple", "C2")
    assert table5_case("speed", 1, d) == ("multiple", "C3")


def test_table3_difference_of_means() -> None:
    rm = RewardModel(W=-np.eye(1), w=np.zeros(1), b=0.0)
    X = np.zeros((6, 4, 1))
    X[:, :, 0] = np.array([0.0, 0.0, 1.0, 1.0, 2.0, 2.0])[:, None]  # r = 0, −0.5, −2
    ratings = np.repeat(np.array([3, 3, 2, 2, 1, 1])[:, None], 4, axis=1)
    t = table3([rm] * 4, X, ratings)
    assert t["HS"] == pytest.approx({"31": 2.0, "32": 0.5, "21": 1.5})
    assert t["overall"]["31"] == pytest.approx(2.0)
    ratings[:, 1] = 3  # MS has only rating 3: pairs are NaN there, overall ignores them
    t = table3([rm] * 4, X, ratings)
    assert math.isnan(t["MS"]["31"]) and t["overall"]["31"] == pytest.approx(2.0)


def test_table4_mean_absolute_error() -> None:
    ss = SteadyStateModel(M=np.zeros((7, 48)), intercept=np.full(7, 0.5))
    S = np.full((2, 7), 0.5)
    S[0, 0] = 0.7
    t = table4(ss, np.zeros((2, 48)), S)
    assert t["hip_rom"] == pytest.approx(0.1) and t["speed"] == 0.0
    assert t["overall"] == pytest.approx(0.1 / 7)


def test_aggregate_nan_aware() -> None:
    agg = aggregate([{"a": 1.0, "b": float("nan")}, {"a": 3.0, "b": 2.0}])
    assert agg["a"] == {"mean": 2.0, "sd": pytest.approx(math.sqrt(2)), "n": 2}
    assert agg["b"]["mean"] == 2.0 and agg["b"]["n"] == 1 and math.isnan(agg["b"]["sd"])


def test_splits_keep_conditions_together() -> None:
    ds = synthetic_study(n_subjects=3, raters=2, seed=1)
    splits = make_splits(ds, 5, seed=3)
    keys = ds.condition_keys()
    for train, val in splits:
        assert not set(keys[train]) & set(keys[val])
        assert len(train) + len(val) == len(ds)
        assert len(set(keys[val])) == round(0.2 * 96)
    again = make_splits(ds, 5, seed=3)
    assert all(np.array_equal(a[1], b[1]) for a, b in zip(splits, again, strict=True))


def test_subject_splits_hold_out_whole_subjects() -> None:
    ds = synthetic_study(n_subjects=5, raters=2, seed=1)
    splits = subject_splits(ds, folds=2, seed=3, repeats=2)
    assert len(splits) == 4
    for rep in (splits[:2], splits[2:]):
        validated = [set(ds.subject[val]) for _, val in rep]
        assert sorted(len(v) for v in validated) == [2, 3]  # 5 subjects in two folds
        assert set.union(*validated) == set(ds.subjects()) and not validated[0] & validated[1]
        for train, val in rep:
            assert not set(ds.subject[train]) & set(ds.subject[val])
            assert len(train) + len(val) == len(ds)
    assert set(ds.subject[splits[0][1]]) != set(ds.subject[splits[2][1]]) or set(
        ds.subject[splits[1][1]]
    ) != set(ds.subject[splits[3][1]])  # the second repeat reshuffles (true for this seed)
    with pytest.raises(ValueError, match="folds"):
        subject_splits(ds, folds=6, seed=0)


def test_cross_validate_small_serial() -> None:
    ds = synthetic_study(n_subjects=4, seed=2)
    seen: list[float] = []
    res = cross_validate(ds, splits=2, seed=0, workers=1, progress=lambda f, m: seen.append(f))
    assert seen[-1] == 1.0
    assert set(res["table3"]) == {"3", "2"} and set(res["table5"]) == {"3", "2"}
    assert res["table3"]["3"]["overall"]["31"]["mean"] > 0
    c = res["table5"]["3"]["overall"]
    assert c["C1"]["mean"] + c["C2"]["mean"] + c["C3"]["mean"] == pytest.approx(100.0)
    assert res["splits"] == 2 and 0 < res["table4"]["overall"]["mean"] < 0.5


def test_cross_validate_rejects_bad_levels() -> None:
    ds = synthetic_study(n_subjects=2, seed=2)
    with pytest.raises(ValueError, match="levels"):
        cross_validate(ds, splits=1, workers=1, levels=(4,), hyper=Hyperparameters())


def test_evaluate_given_splits() -> None:
    ds = synthetic_study(n_subjects=3, seed=4)
    out = evaluate_splits(ds, make_splits(ds, 1, seed=0), Hyperparameters(), levels=(2,))
    assert set(out[0]) == {"table3", "table4", "table5"} and set(out[0]["table5"]) == {"2"}
