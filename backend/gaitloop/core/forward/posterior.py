"""Per-trial Bayesian update of the subject-IPG estimate from the trial's ratings .

The IPG estimator (:mod:`gaitloop.core.forward.ipg`) has a per-subject bias (≈ 0.6 grid steps) that
pooling over a trial's visits cannot remove. The therapist's ratings of those visits carry the
missing information: a phase rated 3 says the settings walked are near the IPG, a 1 that they are
far. This module makes that precise.

**Likelihood** (fitted on the data-collection study, which records every subject's true IPG p).
Deviations are in **device grid steps**, d = (s − p) / step (7,), step = ``SETTING_STEPS`` (BWS
5 kg). Per phase j an ordered-logit model of the rating r ∈ {1, 2, 3}::

    u_j(d) = − Σ_k A_jk d_k²                      (A_j ≥ 0, diagonal; latent units per step²)
    P(r ≥ 2 | d) = σ(u_j − θ_j1),   P(r = 3 | d) = σ(u_j − θ_j1 − Δ_j),   Δ_j > 0

(σ the logistic function; the phase constant c_j of u_j = c_j − dᵀA_j d is absorbed in the
thresholds θ_j1 < θ_j2 = θ_j1 + Δ_j, and the logistic scale is fixed at 1, so A carries the
scale). The negative log-likelihood over all rating rows of all raters is convex in (A_j, θ_j1,
Δ_j) — u is linear in A and the ordered-logit log-probabilities are concave in the linear
predictor and the thresholds — and is minimised per phase by L-BFGS-B with the bounds A ≥ 0,
Δ ≥ 10⁻³. Cross terms of A are not fitted (they would need a semidefinite constraint); the
phases are treated as independent given d (the therapist's bout impression, shared by the four
phases of a walk, makes that an over-count of the evidence).

**Posterior** in a trial. Prior q ~ N(q̂, diag(σ²)) on the IPG q = p / step in grid steps, q̂ the
strategy's pooled estimate, σ the configured prior sd in grid steps
(``ForwardConfig.posterior_sd``); the likelihood of every rated visit v of the trial (settings
s_v, ratings r_v)::

    −log π(q) = ½ Σ_k ((q_k − q̂_k)/σ_k)² − Σ_v Σ_j log P(r_vj | d = s_v/step − q) + const

minimised (MAP) by L-BFGS-B from q̂ within the device range. Without rated visits the MAP is the
prior mean. Pure functions, no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pydantic import ConfigDict
from scipy.optimize import minimize
from scipy.special import expit, log_expit

from ..recommendation import StepContext
from ..settings import N_SETTINGS, SETTING_HI, SETTING_LO, SETTING_STEPS
from ..stored import STORED_CONFIG, FloatMatrix, FloatVector, StoredForm

__all__ = ["STORED_LIKELIHOOD", "RatingLikelihood", "fit_rating_likelihood", "posterior_ipg",
           "rated_visits"]

_MIN_DELTA = 1e-3


def _terms(u: np.ndarray, theta: np.ndarray, delta: np.ndarray, r: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ordered-logit log-probabilities and their derivatives, elementwise.

    Args:
        u: (…, 4) latent values; theta, delta: (4,) thresholds θ_1 and gaps Δ per phase;
        r: (…, 4) ratings 1..3.

    Returns:
        (log P(r | u) (…, 4), ∂/∂u (…, 4), ∂/∂Δ (…, 4)); ∂/∂θ_1 = −∂/∂u.
    """
    z1 = u - theta
    z2 = z1 - delta
    one, three = r <= 1, r >= 3
    two = ~(one | three)
    # r = 2: log(σ(z1) − σ(z2)) = log σ(z1) + log σ(−z2) + log(1 − e^−Δ)
    l1mexp = np.log(-np.expm1(-delta)) + np.zeros_like(u)
    ll = np.where(one, log_expit(-z1),
                  np.where(three, log_expit(z2), log_expit(z1) + log_expit(-z2) + l1mexp))
    du = np.where(one, -expit(z1), np.where(three, expit(-z2), expit(-z1) - expit(z2)))
    dd = np.where(three, -expit(-z2),
                  np.where(two, expit(z2) + 1.0 / np.expm1(delta + np.zeros_like(u)), 0.0))
    return ll, du, dd


@dataclass(frozen=True)
class RatingLikelihood:
    """Per-phase ordered-logit model of the ratings on the deviation from the IPG (grid steps).

    Attributes:
        A: (4, 7) curvature A_jk ≥ 0 per phase j and setting k (latent units per grid step²).
        theta: (4,) lower threshold θ_j1 (latent units).
        delta: (4,) gap Δ_j = θ_j2 − θ_j1 > 0.
        nll: mean negative log-likelihood per rating on the training rows (diagnostic).
    """

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    A: FloatMatrix
    theta: FloatVector
    delta: FloatVector
    nll: float | None = None

    def latent(self, d: np.ndarray) -> np.ndarray:
        """u (…, 4) of deviations d (…, 7) in grid steps."""
        d = np.asarray(d, float)
        return -(d * d) @ self.A.T

    def probabilities(self, d: np.ndarray) -> np.ndarray:
        """P(r = 1, 2, 3 | d): (…, 4, 3) for deviations d (…, 7) in grid steps."""
        u = self.latent(d)
        p2 = expit(u - self.theta)
        p3 = expit(u - self.theta - self.delta)
        return np.stack([1.0 - p2, p2 - p3, p3], axis=-1)

    def log_probabilities(self, d: np.ndarray, ratings: np.ndarray) -> np.ndarray:
        """log P(r_j | d) (…, 4) of ratings (…, 4) 1..3 at deviations d (…, 7) in grid steps."""
        ll, _, _ = _terms(self.latent(d), self.theta, self.delta, np.asarray(ratings, int))
        return ll

    def log_likelihood(self, d: np.ndarray, ratings: np.ndarray) -> float:
        """Σ log P(r | d) over rows: d (n, 7) grid steps, ratings (n, 4) 1..3."""
        return float(self.log_probabilities(d, ratings).sum())

    def to_dict(self) -> dict[str, Any]:
        """The stored form: {"A", "theta", "delta", "nll"}."""
        return STORED_LIKELIHOOD.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RatingLikelihood:
        """Read the stored form; unknown keys are refused."""
        return STORED_LIKELIHOOD.load(d)


STORED_LIKELIHOOD: StoredForm[RatingLikelihood] = StoredForm(RatingLikelihood,
                                                             "ratings likelihood")


def fit_rating_likelihood(settings: np.ndarray, ipg: np.ndarray, ratings: np.ndarray
                          ) -> RatingLikelihood:
    """Maximum-likelihood fit of :class:`RatingLikelihood`, one convex problem per phase.

    Args:
        settings: (N, 7) physical settings walked, one row per rating row (all raters).
        ipg: (N, 7) physical IPG of each row's subject.
        ratings: (N, 4) ratings 1..3 in PHASES order.
    """
    D2 = ((np.asarray(settings, float) - np.asarray(ipg, float)) / SETTING_STEPS) ** 2  # (N, 7)
    R = np.asarray(ratings, int)
    n = len(R)
    A, theta, delta, total = np.zeros((4, N_SETTINGS)), np.zeros(4), np.ones(4), 0.0
    for j in range(R.shape[1]):
        r = R[:, j]

        def f(x: np.ndarray, r: np.ndarray = r) -> tuple[float, np.ndarray]:
            a, t, dl = x[:N_SETTINGS], x[N_SETTINGS], x[N_SETTINGS + 1]
            ll, du, dd = _terms(-(D2 @ a), np.array(t), np.array(dl), r)
            g = np.concatenate([-(du @ D2), [-du.sum()], [dd.sum()]])
            return -float(ll.sum()) / n, -g / n

        x0 = np.concatenate([np.full(N_SETTINGS, 0.1), [-2.0], [1.5]])
        bounds = [(0.0, None)] * N_SETTINGS + [(None, None), (_MIN_DELTA, None)]
        res = minimize(f, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                       options={"maxiter": 2000, "gtol": 1e-9})
        A[j], theta[j], delta[j] = res.x[:N_SETTINGS], res.x[N_SETTINGS], res.x[N_SETTINGS + 1]
        total += float(res.fun)
    return RatingLikelihood(A, theta, delta, total / R.shape[1])


def posterior_ipg(lik: RatingLikelihood, prior_phys: np.ndarray, sd: np.ndarray | float,
                  visits: Sequence[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """MAP of the subject's IPG (physical (7,)) given the trial's rated visits.

    Args:
        lik: the fitted rating likelihood.
        prior_phys: (7,) prior mean, physical units (the strategy's pooled estimate).
        sd: prior sd in grid steps, (7,) or a scalar for all settings (> 0).
        visits: (physical settings (7,), ratings (4,)) of every rated visit of the trial.

    Returns:
        The MAP in physical units, inside the device range; the prior mean without visits.
    """
    q0 = np.clip(np.asarray(prior_phys, float), SETTING_LO, SETTING_HI) / SETTING_STEPS
    if not visits:
        return q0 * SETTING_STEPS
    sig = np.broadcast_to(np.asarray(sd, float), (N_SETTINGS,))
    S = np.stack([np.asarray(s, float) for s, _ in visits]) / SETTING_STEPS  # (n, 7)
    R = np.stack([np.asarray(r, int) for _, r in visits])  # (n, 4)

    def f(q: np.ndarray) -> tuple[float, np.ndarray]:
        d = S - q
        ll, du, _ = _terms(lik.latent(d), lik.theta, lik.delta, R)
        # ∂u_j/∂q_k = 2 A_jk d_k
        g_ll = 2.0 * np.einsum("vj,jk,vk->k", du, lik.A, d)
        z = (q - q0) / sig
        return 0.5 * float(z @ z) - float(ll.sum()), z / sig - g_ll

    bounds = list(zip(SETTING_LO / SETTING_STEPS, SETTING_HI / SETTING_STEPS, strict=True))
    res = minimize(f, q0, jac=True, method="L-BFGS-B", bounds=bounds)
    return np.clip(res.x * SETTING_STEPS, SETTING_LO, SETTING_HI)


def rated_visits(ctx: StepContext) -> list[tuple[np.ndarray, np.ndarray]]:
    """(physical settings (7,), ratings (4,)) of every rated visit of the trial: its history,
    then the current walk."""
    out = [(np.asarray(v.settings, float), np.asarray(v.ratings, int)) for v in ctx.history
           if v.ratings is not None]
    if ctx.ratings is not None:
        out.append((np.asarray(ctx.settings, float), np.asarray(ctx.ratings, int)))
    return out
