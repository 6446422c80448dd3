"""The reward model of one gait phase: r(x) = ½ xᵀWx + wᵀx + b, fitted by eq. (5) of the paper.

Problem (5), for scaled features x_i ∈ ℝⁿ and ratings r_i ∈ {1..S}::

    minimise    Σ_l Σ_i c_i ξ_i^l + λ1 ‖W‖₁ + λ2 ‖w‖₁          (‖W‖₁ = Σ_jk |W_jk|)
    subject to  y_i^l (r(x_i) − l − ½) ≥ 1 − ξ_i^l,  ξ_i^l ≥ 0,   l = 1..S−1
                W = Wᵀ ⪯ −ε I

with y_i^l = +1 if r_i > l + ½ else −1, and sample weights c_i (1 for every rating sample; 0 for
padding rows). The paper writes W ≺ 0; we enforce the closed constraint W ⪯ −εI (ε > 0), and
after solving project W onto it exactly (eigenvalues clipped at −ε), so the returned W is always
strictly negative definite (max eigenvalue ≤ −ε, clipped eigenvalues set to −1.001ε so
rounding cannot undo it); the objective changes by at most the solver tolerance.

Formulation (why it is fast): the reward of each sample is its own variable ρ_i with one dense
equality ρ_i = ½ q_iᵀ vech(W) + x_iᵀw + b, shared by the S−1 hinge rows of that sample, which
are then 2-sparse. The data enter as cvxpy Parameters, so one compiled problem is re-solved
across splits and hyperparameters (:class:`RewardFitter`); Clarabel is called with its
single-threaded QDLDL factorisation (measured fastest here, docs/performance.md).

Solvers: by default :class:`RewardFitter` first runs the dedicated interior-point method of
:mod:`gaitloop.core.reward_ipm` (one dense p × p system per iteration over the *distinct* feature
rows) and falls back to the compiled Clarabel problem whenever its status is not optimal;
``solver="clarabel"`` uses Clarabel only (the reference). Samples carry weights c_i, so identical
rows can be passed once with their count (:func:`gaitloop.core.fitting.merge_rows`).
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pydantic import ConfigDict

from .reward_ipm import solve_ipm
from .stored import STORED_CONFIG, FloatMatrix, FloatVector, Int, StoredForm

if TYPE_CHECKING:
    import cvxpy as cp

try:  # optional: BLAS threads only slow the small dense products of the fast path down
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - not installed
    ThreadpoolController = None

__all__ = [
    "DEFAULT_SOLVER",
    "MIN_SAMPLES",
    "SOLVERS",
    "SOLVER_OPTIONS",
    "STORED_REWARD",
    "RewardFitError",
    "RewardFitter",
    "RewardModel",
    "fit_reward_model",
    "hinge_labels",
    "map_ratings",
    "reward_objective",
]

MIN_SAMPLES = 8
"""Fewest rating samples accepted by :func:`fit_reward_model`."""

SOLVER_TOL = 1e-6
"""Clarabel's gap (absolute and relative) and feasibility tolerance for eq. (5)."""

SOLVER_OPTIONS: dict[str, Any] = {
    "direct_solve_method": "qdldl",
    "iterative_refinement_enable": False,
    "tol_gap_abs": SOLVER_TOL,
    "tol_gap_rel": SOLVER_TOL,
    "tol_feas": SOLVER_TOL,
}
"""Clarabel settings of the fast path: single-threaded QDLDL, no iterative refinement, gap and
feasibility tolerance 1e-6. Measured against 1e-7 on 24 cross-validation fits (N = 410): the
objective moves by ≤ 2.3e-6 relative (S = 2) and ≤ 4e-7 (S = 3), 100× below the 1e-4 we verify
against SCS, for 1–2 fewer interior-point iterations (8–10 % per fit; docs/performance.md).
Tighter than 1e-8 is not reachable reliably: nearly separable ratings stall at "almost solved"."""

RETRY_OPTIONS: dict[str, Any] = {
    "direct_solve_method": "qdldl",
    "iterative_refinement_enable": True,
    "tol_gap_abs": SOLVER_TOL,
    "tol_gap_rel": SOLVER_TOL,
    "tol_feas": SOLVER_TOL,
    "max_iter": 400,
}
"""Used once when the fast path does not return ``optimal``; failing again is an error."""


SOLVERS = ("ipm", "clarabel")
"""``RewardFitter`` solvers: the dedicated interior-point method with Clarabel as the fallback,
or Clarabel only."""

DEFAULT_SOLVER = "ipm"
"""The solver of a ``RewardFitter`` built without one (benchmarks set "clarabel" to time the
reference path through the same callers)."""


class _SingleBlasThread:
    """Context for one fast-path fit: one fit at a time per process, and BLAS limited to one
    thread for the rest of the process from the first fit on (threadpoolctl; a no-op without
    it). The interior-point method is many small numpy operations: multithreaded BLAS only
    slows its small dense products down, and switching OpenBLAS's thread count back and forth
    around every fit made fits on a training thread 3–5× slower (measured). Two fits on two
    threads of one process would only hand the interpreter lock back and forth."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._limited = False

    def __enter__(self) -> None:
        self._lock.acquire()
        if not self._limited:
            self._limited = True
            if ThreadpoolController is not None:
                ThreadpoolController().limit(limits=1, user_api="blas")

    def __exit__(self, *exc: object) -> None:
        self._lock.release()


_single_blas_thread = _SingleBlasThread()


class RewardFitError(ValueError):
    """Bad training data for a reward model, or a solve that did not reach optimality."""


@dataclass(frozen=True)
class RewardModel:
    """r(x) = ½ xᵀWx + wᵀx + b on scaled features.

    Attributes:
        W: (n, n) symmetric, max eigenvalue ≤ −eps.
        w: (n,).
        b: offset; rewards live on the rating scale of ``levels`` (1..S).
        levels: S, the number of rating levels the model was trained on (2 or 3).
        objective: optimal value of eq. (5) at the returned (W, w, b).
        eps: the definiteness margin ε.
    """

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    W: FloatMatrix
    w: FloatVector
    b: float
    levels: Int = 3
    objective: float = float("nan")
    eps: float = 1e-6
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_features(self) -> int:
        return int(self.w.shape[0])

    def value(self, X: np.ndarray) -> np.ndarray | float:
        """Reward of one sample (n,) → float, or of samples (N, n) → (N,)."""
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            return float(0.5 * X @ self.W @ X + self.w @ X + self.b)
        return 0.5 * np.einsum("ij,jk,ik->i", X, self.W, X) + X @ self.w + self.b

    def gradient(self, X: np.ndarray) -> np.ndarray:
        """∇r = Wx + w; (n,) → (n,) or (N, n) → (N, n)."""
        X = np.asarray(X, dtype=float)
        return X @ self.W + self.w  # W symmetric

    def maximiser(self) -> np.ndarray:
        """The unique maximiser x* = −W⁻¹w (scaled features)."""
        return -np.linalg.solve(self.W, self.w)

    def to_dict(self) -> dict[str, Any]:
        """The stored form: {"W", "w", "b", "levels", "objective", "eps", "meta"}."""
        return STORED_REWARD.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RewardModel:
        """Read the stored form; unknown keys are refused (:class:`~.stored.StoredFormatError`)."""
        return STORED_REWARD.load(d)


STORED_REWARD: StoredForm[RewardModel] = StoredForm(RewardModel, "reward model")


def map_ratings(ratings: np.ndarray, levels: int) -> np.ndarray:
    """Raw ratings 1..3 → model scale: levels=3 unchanged; levels=2 maps {1,2}→1, {3}→2."""
    if levels == 3:
        return ratings.astype(np.int64)
    if levels == 2:
        return np.where(ratings >= 3, 2, 1).astype(np.int64)
    raise RewardFitError(f"levels must be 2 or 3, got {levels!r}")


def hinge_labels(mapped: np.ndarray, levels: int) -> np.ndarray:
    """y_i^l of eq. (4): (N, S−1) array of ±1, +1 where the mapped rating exceeds l + ½."""
    thresholds = np.arange(1, levels) + 0.5
    return np.where(mapped[:, None] > thresholds[None, :], 1.0, -1.0)


def reward_objective(
    model: RewardModel, X: np.ndarray, ratings: np.ndarray, l1_quadratic: float, l1_linear: float,
    weights: np.ndarray | None = None,
) -> float:
    """Value of the objective of eq. (5) at ``model`` (raw ratings, optimal slacks; sample
    weights (N,), None: all 1)."""
    mapped = map_ratings(np.asarray(ratings), model.levels)
    y = hinge_labels(mapped, model.levels)
    r = np.asarray(model.value(X))
    c = np.arange(1, model.levels) + 0.5
    loss = np.maximum(0.0, 1.0 - y * (r[:, None] - c[None, :])).sum(axis=1)
    hinge = loss.sum() if weights is None else float(np.asarray(weights, dtype=float) @ loss)
    return float(hinge + l1_quadratic * np.abs(model.W).sum() + l1_linear * np.abs(model.w).sum())


def _check_inputs(
    X: np.ndarray, ratings: np.ndarray | Sequence[int], levels: int, n_samples: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate and return (X float (N, n), raw ratings int (N,), mapped ratings).

    ``n_samples``: the number of rating samples the rows stand for (the sum of their weights;
    None: one per row), checked against MIN_SAMPLES."""
    if levels not in (2, 3):
        raise RewardFitError(f"levels must be 2 or 3, got {levels!r}")
    X = np.asarray(X, dtype=float)
    r = np.asarray(ratings)
    if X.ndim != 2:
        raise RewardFitError(f"X must be a 2-D array (N samples, n features), got shape {X.shape}")
    if r.ndim != 1 or r.shape[0] != X.shape[0]:
        raise RewardFitError(
            f"shape mismatch: X has {X.shape[0]} samples, ratings has shape {r.shape}"
        )
    count = X.shape[0] if n_samples is None else n_samples
    if count < MIN_SAMPLES:
        raise RewardFitError(
            f"too few samples: {count:g} rating samples, need at least {MIN_SAMPLES}"
        )
    if not np.all(np.isfinite(X)):
        raise RewardFitError("X contains NaN or inf")
    rf = r.astype(float)
    if not np.all(np.isfinite(rf)):
        raise RewardFitError("ratings contain NaN or inf")
    if np.any(rf != np.round(rf)) or np.any((rf < 1) | (rf > 3)):
        bad = rf[(rf != np.round(rf)) | (rf < 1) | (rf > 3)][0]
        raise RewardFitError(f"ratings must be integers 1..3, found {bad:g}")
    raw = rf.astype(np.int64)
    mapped = map_ratings(raw, levels)
    if np.unique(mapped).size < 2:
        raise RewardFitError(
            f"only one rating level ({int(mapped[0])} on the {levels}-level scale) in the "
            "training data: a reward model needs at least two"
        )
    return X, raw, mapped


class RewardFitter:
    """A compiled eq. (5) problem for n features, S levels and up to ``capacity`` samples.

    Build once, then call :meth:`fit` many times (cross-validation, hyperparameter search):
    only Parameter values change. Fewer samples than ``capacity`` are padded with zero-weight
    rows, which do not change the optimum.
    """

    def __init__(
        self, n_features: int, levels: int, capacity: int, eps: float = 1e-6,
        solver: str | None = None,
    ) -> None:
        if levels not in (2, 3):
            raise RewardFitError(f"levels must be 2 or 3, got {levels!r}")
        if not eps > 0:
            raise RewardFitError(f"eps must be > 0, got {eps!r}")
        solver = DEFAULT_SOLVER if solver is None else solver
        if solver not in SOLVERS:
            raise RewardFitError(f"solver must be one of {SOLVERS}, got {solver!r}")
        self.n_features, self.levels, self.capacity = int(n_features), levels, int(capacity)
        self.eps, self.solver = float(eps), solver
        self._iu = np.triu_indices(self.n_features, 1)
        self.fallbacks = 0
        """Fits that fell back from the interior-point method to Clarabel."""
        self._problem: cp.Problem | None = None

    @property
    def problem(self) -> cp.Problem:
        """The compiled Clarabel problem (built on first use)."""
        if self._problem is None:
            self._build()
        assert self._problem is not None
        return self._problem

    def _build(self) -> None:
        import cvxpy as cp  # only for the Clarabel path (importing cvxpy takes seconds)

        n, N, L = self.n_features, self.capacity, self.levels - 1
        self.W = cp.Variable((n, n), symmetric=True)
        self.w = cp.Variable(n)
        self.b = cp.Variable()
        rho = cp.Variable(N)
        self._q_diag = cp.Parameter((N, n))
        self._q_off = cp.Parameter((N, self._iu[0].size))
        self._x = cp.Parameter((N, n))
        self._y = [cp.Parameter(N) for _ in range(L)]
        self._c = cp.Parameter(N, nonneg=True)
        self._l1 = cp.Parameter(nonneg=True)
        self._l2 = cp.Parameter(nonneg=True)
        upper = cp.vec(cp.upper_tri(self.W), order="F")
        diag = cp.diag(self.W)
        cons = [
            rho == 0.5 * (self._q_diag @ diag + self._q_off @ upper) + self._x @ self.w + self.b,
            -self.W - self.eps * np.eye(n) >> 0,
        ]
        hinge = 0
        for l in range(L):
            xi = cp.Variable(N, nonneg=True)
            cons.append(xi >= 1 - cp.multiply(self._y[l], rho - (l + 1.5)))
            hinge = hinge + self._c @ xi
        reg = self._l1 * (cp.norm1(diag) + 2 * cp.norm1(upper)) + self._l2 * cp.norm1(self.w)
        self._problem = cp.Problem(cp.Minimize(hinge + reg), cons)

    def fit(
        self,
        X: np.ndarray,
        ratings: np.ndarray | Sequence[int],
        *,
        l1_quadratic: float,
        l1_linear: float,
        weights: np.ndarray | None = None,
    ) -> RewardModel:
        """Solve eq. (5) for scaled X (N, n) and raw ratings (N,) in 1..3; see fit_reward_model.

        ``weights``: c_i ≥ 0 per sample, shape (N,) (None: all 1); a row of weight k stands for
        k identical samples. ``objective`` of the result is eq. (5) with these weights.
        """
        total = None
        if weights is not None:
            total = float(np.sum(np.asarray(weights, dtype=float)))
        X, raw, mapped = _check_inputs(X, ratings, self.levels, total)
        N, n = X.shape
        if n != self.n_features:
            raise RewardFitError(f"X has {n} features, the fitter was built for {self.n_features}")
        for name, lam in (("l1_quadratic", l1_quadratic), ("l1_linear", l1_linear)):
            if not (np.isfinite(lam) and lam >= 0):
                raise RewardFitError(f"{name} must be a finite number ≥ 0, got {lam!r}")
        c = np.ones(N) if weights is None else np.asarray(weights, dtype=float)
        if c.shape != (N,) or not np.all(np.isfinite(c)) or np.any(c < 0):
            raise RewardFitError(f"weights must be (N,) = ({N},) finite and ≥ 0, got shape {c.shape}")
        W = None
        if self.solver == "ipm":
            with _single_blas_thread:
                res = solve_ipm(X, mapped, c, levels=self.levels, l1_quadratic=float(l1_quadratic),
                                l1_linear=float(l1_linear), eps=self.eps)
            if res.status == "optimal":
                W, w, b, status = res.W, res.w, res.b, f"optimal (ipm, {res.iterations} iterations)"
            else:
                self.fallbacks += 1
        if W is None:
            W, w, b, status = self._fit_clarabel(X, mapped, c, float(l1_quadratic), float(l1_linear))
        W = 0.5 * (W + W.T)
        evals, evecs = np.linalg.eigh(W)
        if evals[-1] > -self.eps:  # projection onto W ⪯ −εI, with 0.1 % of ε as rounding margin
            W = (evecs * np.minimum(evals, -1.001 * self.eps)) @ evecs.T
            W = 0.5 * (W + W.T)
        model = RewardModel(
            W=W, w=np.asarray(w, dtype=float).copy(), b=float(b), levels=self.levels, eps=self.eps,
            meta={"n_samples": int(round(c.sum())), "solver_status": status},
        )
        obj = reward_objective(model, X, raw, l1_quadratic, l1_linear, weights=c)
        return RewardModel(model.W, model.w, model.b, model.levels, obj, model.eps, model.meta)

    def _fit_clarabel(
        self, X: np.ndarray, mapped: np.ndarray, c: np.ndarray, l1q: float, l1l: float
    ) -> tuple[np.ndarray, np.ndarray, float, str]:
        """The compiled Clarabel problem (padded with zero-weight rows up to ``capacity``)."""
        N, n = X.shape
        if N > self.capacity:
            raise RewardFitError(f"{N} samples exceed the fitter's capacity of {self.capacity}")
        problem = self.problem
        Xp = np.zeros((self.capacity, n))
        Xp[:N] = X
        i, j = self._iu
        self._q_diag.value = Xp * Xp
        self._q_off.value = 2.0 * Xp[:, i] * Xp[:, j]
        self._x.value = Xp
        y = np.ones((self.capacity, self.levels - 1))
        y[:N] = hinge_labels(mapped, self.levels)
        for l, p in enumerate(self._y):
            p.value = y[:, l]
        cp_ = np.zeros(self.capacity)
        cp_[:N] = c
        self._c.value = cp_
        self._l1.value = l1q
        self._l2.value = l1l
        status = self._solve()
        assert problem.status == status
        return np.asarray(self.W.value, dtype=float), np.asarray(self.w.value, dtype=float), \
            float(np.asarray(self.b.value, dtype=float)), status

    def _solve(self) -> str:
        import cvxpy as cp

        status = "not solved"
        for opts in (SOLVER_OPTIONS, RETRY_OPTIONS):
            try:
                self.problem.solve(solver=cp.CLARABEL, **opts)
                status = str(self.problem.status)
            except cp.error.SolverError as exc:
                status = f"solver error: {exc}"
            if status == cp.OPTIMAL:
                return status
        raise RewardFitError(f"reward model solve did not reach optimality (status: {status})")


def fit_reward_model(
    X: np.ndarray,
    ratings: np.ndarray | Sequence[int],
    *,
    levels: int = 3,
    l1_quadratic: float,
    l1_linear: float,
    eps: float = 1e-6,
    weights: np.ndarray | None = None,
    solver: str | None = None,
) -> RewardModel:
    """Fit one phase's reward model by eq. (5).

    Args:
        X: scaled features, shape (N, n), N ≥ MIN_SAMPLES, all finite.
        ratings: raw ratings 1..3, shape (N,); with ``levels=2`` they are mapped {1,2}→1, {3}→2.
        levels: S = 2 or 3.
        l1_quadratic: λ1 ≥ 0 (elementwise L1 of W).
        l1_linear: λ2 ≥ 0 (L1 of w).
        eps: ε > 0, W ⪯ −εI.
        weights: sample weights c_i ≥ 0, shape (N,) (None: all 1).
        solver: ``"ipm"`` (dedicated method, Clarabel as fallback) or ``"clarabel"``
            (None: :data:`DEFAULT_SOLVER`).

    Returns:
        The fitted :class:`RewardModel`.

    Raises:
        RewardFitError: one rating level only (after mapping), ratings outside 1..3 or not
            integer, NaN/inf, shape mismatch, fewer than MIN_SAMPLES samples, or a solver status
            other than optimal.
    """
    total = None if weights is None else float(np.sum(np.asarray(weights, dtype=float)))
    X_arr, _, _ = _check_inputs(X, ratings, levels, total)
    fitter = RewardFitter(X_arr.shape[1], levels, X_arr.shape[0], eps=eps, solver=solver)
    return fitter.fit(X_arr, ratings, l1_quadratic=l1_quadratic, l1_linear=l1_linear,
                      weights=weights)
