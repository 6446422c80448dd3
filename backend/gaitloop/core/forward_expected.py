"""The step with the largest posterior-expected gain in the therapist's ratings (issue 9, round 9).

Round 9 measured that the ratings are nearly blind to a one-grid-step deviation from the IPG in
four of the seven settings (knee ROM, knee offset, orthosis speed, BWS: all four phases still
rated 3 in 78–97 % of walks) while hip ROM, hip offset and speed show one. ``forward``'s step
towards the IPG estimate moves the setting with the largest estimated gap in grid steps, whatever
the ratings can see of it, and whatever the estimate's uncertainty. This module instead scores
every candidate by the expected ratings sum after it, averaged over the subject's IPG given
everything the trial has shown:

    q ~ N(q̂, diag(σ²))  (prior; q̂ the strategy's pooled estimate, σ per setting, grid steps)
    w(q) ∝ Π_v Π_j P(r_vj | d = s_v/step − q)    (the trial's rated visits, core.ipg_posterior)
    E[sum | u] = Σ_i w_i Σ_j E[r_j | d = u/step − q_i]

by self-normalised importance sampling from the prior (a fixed set of standard-normal draws, so
a recommendation is reproducible). The gain of a candidate u' is E[sum | u'] − E[sum | u_now];
a setting the ratings cannot see, or a direction the posterior is unsure of, earns little. Pure
functions, no I/O.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .ipg_posterior import RatingLikelihood
from .settings import N_SETTINGS, SETTING_STEPS

__all__ = ["expected_rating_step", "expected_rating_sums", "posterior_samples"]

_DRAWS = np.random.default_rng(np.random.SeedSequence([9, 2026])).standard_normal((256, N_SETTINGS))


def posterior_samples(lik: RatingLikelihood, prior_phys: np.ndarray, sd: np.ndarray | float,
                      visits: Sequence[tuple[np.ndarray, np.ndarray]], *,
                      draws: np.ndarray = _DRAWS) -> tuple[np.ndarray, np.ndarray]:
    """Prior draws of the IPG and their posterior weights.

    Args:
        lik: the fitted rating likelihood.
        prior_phys: (7,) prior mean, physical units.
        sd: prior sd in grid steps, (7,) or scalar (> 0).
        visits: (physical settings (7,), ratings (4,)) of the trial's rated visits.
        draws: (n, 7) standard-normal draws.

    Returns:
        (q (n, 7) in grid steps, weights (n,) summing to 1).
    """
    sig = np.broadcast_to(np.asarray(sd, float), (N_SETTINGS,))
    if np.any(sig <= 0):
        raise ValueError("prior sd must be > 0")
    q = np.asarray(prior_phys, float) / SETTING_STEPS + draws * sig
    logw = np.zeros(len(q))
    if visits:
        S = np.stack([np.asarray(s, float) for s, _ in visits]) / SETTING_STEPS  # (v, 7)
        R = np.stack([np.asarray(r, int) for _, r in visits])  # (v, 4)
        d = S[None, :, :] - q[:, None, :]  # (n, v, 7)
        logw = lik.log_probabilities(d, np.broadcast_to(R, d.shape[:2] + (4,))).sum(axis=(1, 2))
    w = np.exp(logw - logw.max())
    return q, w / w.sum()


def expected_rating_sums(lik: RatingLikelihood, q: np.ndarray, w: np.ndarray,
                         settings: np.ndarray) -> np.ndarray:
    """Posterior-expected ratings sum (4..12) at each row of ``settings`` (m, 7) physical,
    given IPG draws q (n, 7) in grid steps and their weights w (n,); returns (m,)."""
    d = np.asarray(settings, float)[:, None, :] / SETTING_STEPS - q[None, :, :]  # (m, n, 7)
    p = lik.probabilities(d)  # (m, n, 4, 3)
    per_draw = (p * np.array([1.0, 2.0, 3.0])).sum(axis=(-1, -2))  # (m, n)
    return per_draw @ w


def expected_rating_step(lik: RatingLikelihood, prior_phys: np.ndarray, sd: np.ndarray | float,
                         visits: Sequence[tuple[np.ndarray, np.ndarray]], current: np.ndarray,
                         cands: Sequence[tuple], *, min_gain: float = 0.05, step_cost: float = 0.0,
                         ) -> tuple[tuple | None, np.ndarray]:
    """The candidate with the largest posterior-expected gain of the ratings sum.

    Args:
        lik, prior_phys, sd, visits: as :func:`posterior_samples`.
        current: (7,) physical settings now.
        cands: candidates (setting index, direction, grid steps, physical settings (7,)).
        min_gain: a candidate must gain more than this (ratings-sum points) to be proposed.
        step_cost: subtracted per grid step beyond the first (prefers the smaller of two moves
            that gain alike).

    Returns:
        (the chosen candidate or None, expected gain per candidate (len(cands),)).
    """
    if not cands:
        return None, np.zeros(0)
    q, w = posterior_samples(lik, prior_phys, sd, visits)
    rows = np.vstack([np.asarray(current, float)] + [np.asarray(c[3], float) for c in cands])
    e = expected_rating_sums(lik, q, w, rows)
    gains = e[1:] - e[0]
    score = gains - step_cost * (np.array([c[2] for c in cands], float) - 1.0)
    i = int(np.argmax(score))
    return (cands[i] if score[i] > min_gain else None), gains
