"""The dedicated interior-point method for eq. (5) against Clarabel (the reference), its fallback,
and the merge of identical rows into weighted ones (same optimum with and without merging)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gaitloop.core import reward as reward_mod
from gaitloop.core.fitting import fit_rewards, merge_rows
from gaitloop.core.hyperparameters import Hyperparameters
from gaitloop.core.reward import RewardFitter, map_ratings, reward_objective
from gaitloop.core.reward_ipm import IpmResult, solve_ipm
from gaitloop.core.scaling import Scaler

N_PROBLEMS = 12


def _problem(seed: int, N: int = 90, n: int = 12) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Random features, ratings 1..3 from a noisy concave reward, random λ1, λ2 (some 0)."""
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((N, n))
    A = rng.standard_normal((n, n))
    W = -(A @ A.T) / n - 0.1 * np.eye(n)
    r = 0.5 * np.einsum("ij,jk,ik->i", X, W, X) + X @ rng.standard_normal(n) \
        + rng.standard_normal(N)
    ratings = np.digitize(r, np.quantile(r, [1 / 3, 2 / 3])) + 1
    l1q = 0.0 if seed % 5 == 4 else float(rng.uniform(0.05, 2.0))
    l1l = 0.0 if seed % 7 == 6 else float(rng.uniform(0.05, 2.0))
    return X, ratings, l1q, l1l


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(1.0, abs(b))


@pytest.mark.parametrize("levels", [3, 2])
@pytest.mark.parametrize("padded", [False, True])
def test_ipm_matches_clarabel_on_random_problems(levels: int, padded: bool) -> None:
    fallbacks = 0
    for seed in range(N_PROBLEMS):
        X, r, l1q, l1l = _problem(seed + 100 * levels)
        c = None
        if padded:  # zero-weight rows with arbitrary features and ratings do not change the optimum
            rng = np.random.default_rng(seed)
            X = np.vstack([X, rng.standard_normal((30, X.shape[1]))])
            r = np.concatenate([r, rng.integers(1, 4, 30)])
            c = np.concatenate([np.ones(len(r) - 30), np.zeros(30)])
        fast = RewardFitter(X.shape[1], levels, len(X))
        ref = RewardFitter(X.shape[1], levels, len(X), solver="clarabel")
        a = fast.fit(X, r, l1_quadratic=l1q, l1_linear=l1l, weights=c)
        b = ref.fit(X, r, l1_quadratic=l1q, l1_linear=l1l, weights=c)
        fallbacks += fast.fallbacks
        # both within Clarabel's tolerance (1e-6) of the optimum; the fast path is never worse
        assert _rel(a.objective, b.objective) <= 1e-5, (seed, a.objective, b.objective)
        assert a.objective <= b.objective + 1e-6 * max(1.0, abs(b.objective))
        assert np.linalg.eigvalsh(a.W)[-1] <= -a.eps
        if padded:
            keep = c > 0
            assert np.isclose(a.objective, reward_objective(a, X[keep], r[keep], l1q, l1l))
    assert fallbacks <= 1  # the fast path solves (nearly) every problem itself


def test_ipm_status_and_accuracy_directly() -> None:
    X, r, l1q, l1l = _problem(3)
    res = solve_ipm(X, map_ratings(r, 3), np.ones(len(r)), levels=3, l1_quadratic=l1q,
                    l1_linear=l1l, eps=1e-6)
    assert res.status == "optimal" and res.iterations < 60 and res.gap <= 1e-6
    assert np.allclose(res.W, res.W.T)


def test_non_optimal_ipm_falls_back_to_clarabel(monkeypatch: pytest.MonkeyPatch) -> None:
    X, r, l1q, l1l = _problem(1)
    n = X.shape[1]

    def failing(*args: object, **kwargs: object) -> IpmResult:
        return IpmResult(np.zeros((n, n)), np.zeros(n), 0.0, "max_iter", 60, np.nan, 1.0)

    monkeypatch.setattr(reward_mod, "solve_ipm", failing)
    fitter = RewardFitter(n, 3, len(X))
    model = fitter.fit(X, r, l1_quadratic=l1q, l1_linear=l1l)
    ref = RewardFitter(n, 3, len(X), solver="clarabel").fit(X, r, l1_quadratic=l1q, l1_linear=l1l)
    assert fitter.fallbacks == 1
    assert model.meta["solver_status"] == "optimal"
    assert model.objective == pytest.approx(ref.objective, rel=1e-9)


def test_merge_rows_sums_weights_per_distinct_pair() -> None:
    X = np.array([[0.0, 1.0], [0.0, 1.0], [2.0, 3.0], [0.0, 1.0], [2.0, 3.0]])
    r = np.array([3, 3, 1, 2, 2])
    Xm, rm, cm = merge_rows(X, r, levels=3)
    assert Xm.tolist() == [[0.0, 1.0], [2.0, 3.0], [0.0, 1.0], [2.0, 3.0]]
    assert rm.tolist() == [3, 1, 2, 2] and cm.tolist() == [2.0, 1.0, 1.0, 1.0]
    Xm, rm, cm = merge_rows(X, r, levels=2, weights=np.array([1.0, 2.0, 1.0, 1.0, 1.0]))
    # on S = 2, ratings 1 and 2 are one label: (2, 3) rated 1 and rated 2 merge
    assert Xm.tolist() == [[0.0, 1.0], [2.0, 3.0], [0.0, 1.0]]
    assert map_ratings(rm, 2).tolist() == [2, 1, 1] and cm.tolist() == [3.0, 2.0, 1.0]


def _duplicated(seed: int) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A random problem where every row appears twice, with the same or another rating."""
    X, r, l1q, l1l = _problem(seed, N=60)
    rng = np.random.default_rng(seed)
    r2 = np.where(rng.random(len(r)) < 0.65, r, rng.integers(1, 4, len(r)))
    return np.vstack([X, X]), np.concatenate([r, r2]), l1q, l1l


@pytest.mark.parametrize("solver", ["ipm", "clarabel"])
@pytest.mark.parametrize("levels", [3, 2])
def test_merged_rows_give_the_same_model(solver: str, levels: int) -> None:
    tol = 1e-7 if solver == "ipm" else 1e-5  # Clarabel stops at 1e-6
    for seed in range(6):
        X, r, l1q, l1l = _duplicated(seed)
        Xm, rm, cm = merge_rows(X, r, levels)
        assert len(Xm) < len(X)
        fitter = RewardFitter(X.shape[1], levels, len(X), solver=solver)
        full = fitter.fit(X, r, l1_quadratic=l1q, l1_linear=l1l)
        merged = fitter.fit(Xm, rm, l1_quadratic=l1q, l1_linear=l1l, weights=cm)
        assert _rel(merged.objective, full.objective) <= tol
        # the merged model's objective on the unmerged rows is the same number
        assert reward_objective(merged, X, r, l1q, l1l) == pytest.approx(merged.objective, rel=1e-12)
        if solver == "ipm":
            assert np.allclose(merged.W, full.W, atol=1e-6)
            assert np.allclose(merged.w, full.w, atol=1e-6)
            assert merged.b == pytest.approx(full.b, abs=1e-6)


@pytest.fixture(scope="module")
def simulated_study():  # type: ignore[no-untyped-def]
    from gaitloop.sim.study import simulate_study

    return simulate_study(3, 0, 2).to_dataset()


def test_merging_on_a_simulated_study(simulated_study) -> None:  # type: ignore[no-untyped-def]
    ds = simulated_study
    X = Scaler.fit(ds.features).transform(ds.features)
    for S in (3, 2):
        hyper = replace(Hyperparameters(), levels=S)
        fitter = RewardFitter(X.shape[2], S, len(ds))
        merged = fit_rewards(X, ds.ratings, hyper, fitter)
        full = fit_rewards(X, ds.ratings, hyper, fitter, merge=False)
        for j, (a, b) in enumerate(zip(merged, full, strict=True)):
            Xm, _, _ = merge_rows(X[:, j], ds.ratings[:, j], S)
            assert len(Xm) < len(ds)  # the two raters agree on some conditions
            assert _rel(a.objective, b.objective) <= 1e-7
            assert np.allclose(a.W, b.W, atol=1e-6) and np.allclose(a.w, b.w, atol=1e-6)
