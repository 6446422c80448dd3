"""Reward model (eq. 5) against an independent SCS formulation, plus validation errors."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from gaitloop.core.reward import (
    MIN_SAMPLES,
    RewardFitError,
    RewardFitter,
    fit_reward_model,
    map_ratings,
    reward_objective,
)
from gaitloop.core.reward_conic import solve_conic
from tests.unit.helpers import quadratic_ratings

L1Q, L1L = 0.3, 0.2


def scs_reference(X: np.ndarray, ratings: np.ndarray, levels: int, eps: float = 1e-6) -> float:
    """Eq. (5) written out naively (full symmetric W, explicit r^l per level), solved by SCS."""
    N, n = X.shape
    r = np.where(ratings >= 3, 2, 1) if levels == 2 else ratings
    W = cp.Variable((n, n), symmetric=True)
    w = cp.Variable(n)
    b = cp.Variable()
    quad = cp.hstack([cp.sum(cp.multiply(W, np.outer(x, x))) for x in X])
    cons = [W << -eps * np.eye(n)]
    loss = 0
    for l in range(1, levels):
        y = np.where(r > l + 0.5, 1.0, -1.0)
        xi = cp.Variable(N)
        r_l = 0.5 * quad + X @ w + b - l - 0.5
        cons += [cp.multiply(y, r_l) >= 1 - xi, xi >= 0]
        loss = loss + cp.sum(xi)
    prob = cp.Problem(cp.Minimize(loss + L1Q * cp.sum(cp.abs(W)) + L1L * cp.norm1(w)), cons)
    prob.solve(solver=cp.SCS, eps_abs=1e-10, eps_rel=1e-10, max_iters=200_000)
    assert prob.status == cp.OPTIMAL
    return float(prob.value)


@pytest.mark.parametrize("levels", [3, 2])
def test_objective_matches_scs_reference(levels: int) -> None:
    X, _, ratings = quadratic_ratings(60, n_features=3, noise=0.3, seed=1)
    model = fit_reward_model(X, ratings, levels=levels, l1_quadratic=L1Q, l1_linear=L1L)
    ref = scs_reference(X, ratings, levels)
    assert model.objective == pytest.approx(ref, rel=1e-4)
    # feasibility of the returned point, and its objective recomputed from scratch
    np.testing.assert_array_equal(model.W, model.W.T)
    assert np.linalg.eigvalsh(model.W).max() <= -model.eps
    assert reward_objective(model, X, ratings, L1Q, L1L) == pytest.approx(model.objective)


def test_direct_clarabel_matches_cvxpy_path() -> None:
    X, _, ratings = quadratic_ratings(80, n_features=4, noise=0.3, seed=2)
    a = fit_reward_model(X, ratings, levels=3, l1_quadratic=L1Q, l1_linear=L1L)
    b = solve_conic(X, ratings, levels=3, l1_quadratic=L1Q, l1_linear=L1L)
    assert a.objective == pytest.approx(b.objective, rel=1e-5)


@pytest.mark.parametrize("levels", [3, 2])
def test_recovers_ordering_of_known_quadratic(levels: int) -> None:
    X, W_true, ratings = quadratic_ratings(200, n_features=4, noise=0.0, seed=3)
    model = fit_reward_model(X, ratings, levels=levels, l1_quadratic=0.01, l1_linear=0.01)
    X_test = np.random.default_rng(9).standard_normal((300, 4))
    true = 0.5 * np.einsum("ij,jk,ik->i", X_test, W_true, X_test)
    pred = model.value(X_test)
    # rank correlation between the learned and the true reward
    rho = np.corrcoef(np.argsort(np.argsort(true)), np.argsort(np.argsort(pred)))[0, 1]
    assert rho > 0.9
    assert np.linalg.eigvalsh(model.W).max() <= -model.eps
    # the learned maximiser is near the true one (the origin)
    assert np.linalg.norm(model.maximiser()) < 0.5


def test_levels_two_maps_ratings() -> None:
    np.testing.assert_array_equal(map_ratings(np.array([1, 2, 3]), 2), [1, 1, 2])
    X, _, ratings = quadratic_ratings(60, n_features=3, noise=0.3, seed=4)
    model = fit_reward_model(X, ratings, levels=2, l1_quadratic=L1Q, l1_linear=L1L)
    good, bad = model.value(X[ratings == 3]).mean(), model.value(X[ratings < 3]).mean()
    assert good > bad


def test_fitter_is_reusable_and_pads() -> None:
    X, _, ratings = quadratic_ratings(70, n_features=3, noise=0.3, seed=5)
    fitter = RewardFitter(3, 3, capacity=70)
    full = fitter.fit(X, ratings, l1_quadratic=L1Q, l1_linear=L1L)
    part = fitter.fit(X[:50], ratings[:50], l1_quadratic=L1Q, l1_linear=L1L)
    direct = fit_reward_model(X[:50], ratings[:50], l1_quadratic=L1Q, l1_linear=L1L)
    assert part.objective == pytest.approx(direct.objective, rel=1e-5)
    assert full.objective > part.objective


def test_model_round_trip() -> None:
    X, _, ratings = quadratic_ratings(40, n_features=3, noise=0.3, seed=6)
    m = fit_reward_model(X, ratings, l1_quadratic=L1Q, l1_linear=L1L)
    m2 = type(m).from_dict(m.to_dict())
    np.testing.assert_array_equal(m.W, m2.W)
    np.testing.assert_allclose(m.gradient(X[0]), m.W @ X[0] + m.w)


def _data() -> tuple[np.ndarray, np.ndarray]:
    X, _, ratings = quadratic_ratings(30, n_features=3, seed=7)
    return X, ratings


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("one-level", "only one rating level"),
        ("one-level-binary", "only one rating level"),
        ("out-of-range", "integers 1..3"),
        ("non-integer", "integers 1..3"),
        ("nan-X", "NaN or inf"),
        ("inf-X", "NaN or inf"),
        ("nan-rating", "NaN or inf"),
        ("shape", "shape mismatch"),
        ("1d-X", "2-D"),
        ("few", "too few samples"),
        ("levels", "levels must be 2 or 3"),
    ],
)
def test_bad_input_raises(case: str, message: str) -> None:
    X, r = _data()
    r = r.astype(float)
    levels = 3
    if case == "one-level":
        r[:] = 2
    elif case == "one-level-binary":
        r[:] = np.where(r == 3, 2, r)
        levels = 2
    elif case == "out-of-range":
        r[0] = 4
    elif case == "non-integer":
        r[0] = 1.5
    elif case == "nan-X":
        X[3, 1] = np.nan
    elif case == "inf-X":
        X[3, 1] = np.inf
    elif case == "nan-rating":
        r[2] = np.nan
    elif case == "shape":
        r = r[:-1]
    elif case == "1d-X":
        X = X[:, 0]
    elif case == "few":
        X, r = X[: MIN_SAMPLES - 1], r[: MIN_SAMPLES - 1]
    elif case == "levels":
        levels = 4
    with pytest.raises(RewardFitError, match=message):
        fit_reward_model(X, r, levels=levels, l1_quadratic=L1Q, l1_linear=L1L)


def test_non_optimal_status_is_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    X, r = _data()
    fitter = RewardFitter(3, 3, capacity=30, solver="clarabel")

    def fake_solve(*args: object, **kwargs: object) -> None:
        fitter.problem._status = "infeasible"  # type: ignore[attr-defined]

    monkeypatch.setattr(fitter.problem, "solve", fake_solve)
    monkeypatch.setattr(type(fitter.problem), "status", property(lambda self: self._status))
    with pytest.raises(RewardFitError, match="did not reach optimality.*infeasible"):
        fitter.fit(X, r, l1_quadratic=L1Q, l1_linear=L1L)
