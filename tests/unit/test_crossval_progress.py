"""Cross-validation: progress messages with the time left, and the fast path against the
reference path (Clarabel on unmerged rows) on the same splits (both solve eq. (5) to 1e-6;
flat optima let the rewards differ by a little more than that)."""

from __future__ import annotations

import numpy as np

from gaitloop.core.crossval import cross_validate, evaluate_splits, time_left_message
from gaitloop.core.evaluation import make_splits
from gaitloop.core.hyperparameters import Hyperparameters
from gaitloop.core.synthetic import synthetic_study


def test_time_left_message() -> None:
    assert time_left_message(0, 500, 0.0, 2) == "0/500 splits, timing the first ones"
    assert time_left_message(100, 500, 10.0, 2) == "100/500 splits, about 40 s left"
    msg = time_left_message(100, 500, 12.0, 2, rate=0.1)
    assert msg == "100/500 splits, about 40 s left (500 splits: about 52 s with 2 workers)"
    msg = time_left_message(10, 500, 5.0, 1, rate=0.5)
    assert msg == "10/500 splits, about 4.1 min left (500 splits: about 4.2 min with 1 worker)"


def test_cross_validate_reports_time_left() -> None:
    ds = synthetic_study(n_subjects=3, raters=2, seed=1)
    seen: list[tuple[float, str]] = []
    out = cross_validate(ds, splits=4, seed=0, workers=1, progress=lambda f, m: seen.append((f, m)),
                         chunk_size=1)
    assert seen[0] == (0.0, "0/4 splits, timing the first ones")
    assert [f for f, _ in seen] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert all(" s left" in m for _, m in seen[1:])
    # the whole run's estimate once a rate after the first chunk is known (1 worker: 2 splits)
    assert "(4 splits: about " not in seen[1][1] and "(4 splits: about " not in seen[2][1]
    assert all("(4 splits: about " in m and m.endswith("with 1 worker)") for _, m in seen[3:])
    assert out["solver"] == "ipm" and out["merge"] is True


def test_fast_path_matches_reference_path() -> None:
    ds = synthetic_study(n_subjects=4, raters=2, seed=3)
    splits = make_splits(ds, 2, seed=0)
    hyper = Hyperparameters()
    fast = evaluate_splits(ds, splits, hyper, (3, 2))
    ref = evaluate_splits(ds, splits, hyper, (3, 2), solver="clarabel", merge=False)
    for a, b in zip(fast, ref, strict=True):
        for S in ("3", "2"):
            for phase, row in a["table3"][S].items():
                for pair, v in row.items():
                    w = b["table3"][S][phase][pair]
                    assert np.isnan(v) == np.isnan(w)
                    assert np.isnan(v) or abs(v - w) <= 5e-3 * max(1.0, abs(w))
            assert a["table5"][S]["overall"] == b["table5"][S]["overall"]
        assert a["table4"] == b["table4"]
