"""Forward-sensitivity strategy (issue 9): invert through x(s), not through s ≈ Mx.

Forward model (:mod:`gaitloop.core.forward_model`, with the configuration, ensemble members and
:func:`train_forward`; per phase, fitted on the data-collection study, one row per condition)::

    x_i = a_subject(i) + J0 (s̃_i − s̃_ref) + Q (s̃_i − s̃_ref)²        (48 scaled features)

with subject fixed effects a (the subject's own gait is unknown at test time, so it is removed by
within-subject centring), a linear term J0 (48 × 7) and a per-setting quadratic term Q (48 × 7):
Table VIII varies settings one (or two) at a time, so cross terms are not identifiable and are not
fitted. Ridge penalty ``l2`` on standardised columns. The sensitivity at s̃ is
J(s̃) = J0 + 2 Q diag(s̃ − s̃_ref) = ∂x/∂s̃ (the paper's Remark 1 allows any steady-state model).

Online, the model is **anchored at the current measurement**: a candidate move s → s' predicts
x' = x_now + f(s') − f(s) (f without the subject term), so the subject's own offsets come from the
measurement, not from the population. The reward models r_j of the paper evaluate x'; the
first-order view is Δr ≈ ∇r(x)ᵀ J Δs̃ (the reward gradient pulled back through J; reported per
setting in ``Recommendation.delta``), the step is chosen on the exact quadratic reward of the
prediction, which also penalises overshoot.

Step choice: every unlocked setting, both directions, 1..``max_steps[k]`` grid steps (one setting
per adaptation, possibly several grid steps: a 5-kg BWS step changes almost nothing, so BWS moves
by 2–3 grid steps or not at all). Utility U(x) = Σ_j min(r_j(x_j), r* + cap) with r* the rating-3
boundary of the reward scale (1.5 for S = 2, 2.5 for S = 3): a phase that is already good earns
nothing for getting "better", and a phase may not be sacrificed for another. The candidate with the
largest expected gain U(x') − U(x) *per adaptation*, minus a small cost per extra grid step, is
proposed.

Stop (closed loop): every phase's current reward ≥ r* + ``margin`` ("converged"), or no candidate
gains more than ``min_gain`` ("converged": the model sees nothing worth a step), or nothing feasible
("blocked"). ``margin``, ``min_gain`` and ``max_steps`` are tuned on simulated closed-loop trials of
the *training* subjects (``gaitloop.sim.tuning``), never on Table V or on test subjects.

Subject-IPG target (``target``; :mod:`gaitloop.core.ipg_model`): every measurement gives an
estimate of the subject's own physiological settings; the estimates of the trial's last
``ipg_pool`` visits (or its ``ipg_best`` best-rated ones) are averaged, and while some setting is
more than ``target_tol`` grid steps from that estimate the strategy steps the setting with the
largest gap (as many grid steps as the gap, up to ``max_steps``); within tolerance everywhere, the
reward utility below decides. Without an estimator in the bundle: the utility only. With
``ipg_body`` (round 4) the estimate also uses the subject's height and mass
(``StepContext.height_m``/``mass_kg``) when the context has both and the bundle's estimator was
fitted with them; otherwise the estimator without covariates. With ``posterior`` (round 6,
default on with a prior sd of 0.5 grid steps; :mod:`gaitloop.core.ipg_posterior`) the pooled estimate is the prior mean of a
Bayesian update from every rated visit of the trial (an ordered-logit likelihood of the ratings
on the deviation from the IPG in grid steps, fitted on the training study and stored in the
bundle), and the strategy steps to the posterior MAP instead.

Per-subject adaptation (:mod:`gaitloop.core.forward_adapt`, ``adapt``; only when the context
carries the therapist's ratings): phases rated 3 earn nothing and pay ``keep_weight`` per unit of
predicted drop; phases below 3 use the population reward plus a per-subject offset learnt from the
trial's ratings; a step after which the ratings sum fell by ≥ ``revert_drop`` is undone; settings
already visited in the trial are not proposed again; the model-based ``margin`` stop is replaced by
"stop when the therapist rated all four phases 3" (``stop_when_rated``); while the ratings say
"not yet" the threshold is ``min_gain_rated`` (−1 by default: the best unvisited step is taken, a
ratings-guided local search); with ``stuck_fallback="mean_reversion"`` a step towards the
training population's mean IPG instead. Without ratings the strategy is the population one.

Confidence: an ensemble of members fitted on bootstrap resamples of the training subjects (reward
models and forward model both refitted); every member runs the same choice; ``confidence`` is the
share of members that propose the same setting and direction (or also stop), ``unsure`` when it is
below ``unsure_below``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .control import Recommendation, StepContext
from .forward_adapt import best_visit, estimate_bounds, revert_target, subject_offsets, visited
from .forward_expected import expected_rating_step
from .forward_model import (
    ForwardBundle,
    ForwardConfig,
    ForwardMember,
    ForwardModel,
    fit_forward,
    train_forward,
)
from .forward_moves import (
    Candidate,
    MedianIpg,
    candidates,
    mean_reversion_step,
    pooled_ipg,
    return_candidate,
    revert_candidate,
    subject_body,
    target_step,
)
from .ipg_model import IpgModel
from .ipg_posterior import posterior_ipg, rated_visits
from .phases import PHASES
from .reward import RewardModel
from .settings import N_SETTINGS, SETTING_KEYS, SETTING_STEPS, as_array, denormalise, normalise

__all__ = [
    "ForwardBundle",
    "ForwardConfig",
    "ForwardMember",
    "ForwardModel",
    "ForwardRecommender",
    "fit_forward",
    "train_forward",
]

def _boundary(levels: int) -> float:
    return 1.5 if levels == 2 else 2.5


def _rewards(rewards: Sequence[RewardModel], x48: np.ndarray) -> np.ndarray:
    """Predicted rewards (4,) of one stacked scaled measurement (48,), or (n, 4) of (n, 48)."""
    x = np.asarray(x48, dtype=float)
    x = x.reshape(x.shape[:-1] + (len(PHASES), -1))
    return np.stack([0.5 * np.einsum("...i,ij,...j->...", x[..., j, :], rm.W, x[..., j, :])
                     + x[..., j, :] @ rm.w + rm.b for j, rm in enumerate(rewards)], axis=-1)



@dataclass(frozen=True)
class _Trial:
    """What the trial's own ratings say (None/empty without ratings or with ``adapt`` off)."""

    done: np.ndarray | None = None  # (4,) bool: phase rated 3 now
    revert: Candidate | None = None


def _evaluate(
    rewards: Sequence[RewardModel], fwd: ForwardModel, x48: np.ndarray, s_now: np.ndarray,
    cands: list[Candidate],
) -> tuple[np.ndarray, np.ndarray]:
    """(predicted rewards now (4,), predicted rewards after each candidate (n, 4))."""
    r_now = _rewards(rewards, x48)
    if not cands:
        return r_now, np.zeros((0, len(PHASES)))
    xs = np.stack([fwd.predict_from(x48, s_now, normalise(c[3])) for c in cands])
    return r_now, _rewards(rewards, xs)


def _gains(
    r_now: np.ndarray, r_c: np.ndarray, cfg: ForwardConfig, rstar: float,
    trial: _Trial, offset: np.ndarray,
) -> np.ndarray:
    """Expected utility gain of each candidate (n,). Without ratings: Σ_j min(r_j, r* + cap).
    With them: phases below 3 gain min(r̂_j, hi_j) with r̂ = r + offset and
    hi_j = max(r* + cap, r̂_j(now) + cap); phases rated 3 earn nothing and pay ``keep_weight``
    per unit of predicted drop."""
    if trial.done is None:
        hi = rstar + cfg.cap
        return (np.minimum(r_c, hi) - np.minimum(r_now, hi)).sum(axis=1)
    now = r_now + offset
    hi = np.maximum(rstar + cfg.cap, now + cfg.cap)
    up = np.minimum(r_c + offset, hi) - np.minimum(now, hi)
    down = cfg.keep_weight * np.minimum(0.0, r_c - r_now)
    return np.where(trial.done, down, up).sum(axis=1)


def _decide(
    r_now: np.ndarray, gains: np.ndarray, cfg: ForwardConfig, rstar: float,
    cands: list[Candidate], trial: _Trial = _Trial(), target: Candidate | None = None,
    stop_without_target: bool = False,
) -> tuple[Candidate | None, str, np.ndarray]:
    """(best candidate or None, reason, best signed gain per setting) — the stop rule; ``target``
    is the step towards the subject-IPG estimate (taken unless the ratings say stop or revert);
    with ``stop_without_target`` no target means stop (``ForwardConfig.aim_fallback`` "stop")."""
    per_setting = np.zeros(N_SETTINGS)
    for c, g in zip(cands, gains, strict=True):
        if abs(g) > abs(per_setting[c[0]]):
            per_setting[c[0]] = c[1] * g
    if trial.done is not None:
        if cfg.stop_when_rated and bool(np.all(trial.done)):
            return None, "converged", per_setting
        if trial.revert is not None:
            return trial.revert, "step", per_setting
    if target is not None:
        return target, "step", per_setting
    if stop_without_target:
        return None, "converged", per_setting
    if trial.done is None and np.all(r_now >= rstar + cfg.margin):
        return None, "converged", per_setting
    if not cands:
        return None, "blocked", per_setting
    score = gains - cfg.step_cost * (np.array([c[2] for c in cands]) - 1)
    i = int(np.argmax(score))
    if score[i] <= (cfg.min_gain if trial.done is None else cfg.min_gain_rated):
        return None, "converged", per_setting
    return cands[i], "step", per_setting


class ForwardRecommender:
    """The forward-sensitivity strategy (``forward``) with ensemble confidence.

    Args:
        model: a :class:`~gaitloop.core.model.TrainedModel` whose ``forward`` bundle is set
            (:func:`train_forward`); its scaler and reward models are used.
        config: overrides the bundle's configuration (tuning).
        ensemble: False skips the members (no confidence; faster, for tuning).
    """

    name = "forward"

    def __init__(self, model: Any, config: ForwardConfig | None = None, *, ensemble: bool = True) -> None:
        bundle = getattr(model, "forward", None)
        if bundle is None:
            raise ValueError("this model has no forward model (train it with train_forward)")
        self.model = model
        self.bundle: ForwardBundle = bundle
        self.config = config or bundle.config
        self.ensemble = ensemble

    def _trial(self, ctx: StepContext) -> _Trial:
        cfg = self.config
        if not cfg.adapt or ctx.ratings is None:
            return _Trial()
        target = revert_target(ctx, cfg.revert_drop)
        revert = None if target is None else revert_candidate(ctx, target)
        if revert is None:
            best = best_visit(ctx, cfg.return_drop)
            revert = None if best is None else return_candidate(ctx, cfg, best)
        return _Trial(np.asarray(ctx.ratings) >= 3, revert)

    def _one(
        self, rewards: Sequence[RewardModel], fwd: ForwardModel, levels: int, ctx: StepContext,
        x48: np.ndarray, cands: list[Candidate], trial: _Trial,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(corrected rewards now (4,), gains (n,)) of one model."""
        r_now, r_c = _evaluate(rewards, fwd, x48, normalise(as_array(ctx.settings)), cands)
        offset = np.zeros(len(PHASES))
        if trial.done is not None:
            offset = subject_offsets(ctx, lambda f: _rewards(rewards, self.model.scale(f).reshape(-1)),
                                     levels, self.config.offset_prior)
        return r_now + offset, _gains(r_now, r_c, self.config, _boundary(levels), trial, offset)

    def recommend(self, ctx: StepContext) -> Recommendation:
        m, cfg, bundle = self.model, self.config, self.bundle
        rewards = bundle.rewards or m.rewards
        levels = bundle.levels or m.hyper.levels
        x48 = m.scale(np.asarray(ctx.features, dtype=float)).reshape(-1)
        current = as_array(ctx.settings)
        ctx = replace(ctx, locked=frozenset(ctx.locked))
        trial = self._trial(ctx)
        seen = visited(ctx) if trial.done is not None and cfg.no_revisit else []
        cands = candidates(ctx, cfg, seen)
        rstar = _boundary(levels)
        r_now, g_main = self._one(rewards, bundle.forward, levels, ctx, x48, cands, trial)
        evals = []
        if (self.ensemble or cfg.bagging) and bundle.members:
            evals = [self._one(mem.rewards, mem.forward, levels, ctx, x48, cands, trial)
                     for mem in bundle.members]
        if cfg.bagging and evals:
            r_now = np.mean([r_now] + [e[0] for e in evals], axis=0)
            g_main = np.mean([g_main] + [e[1] for e in evals], axis=0)
        mean = bundle.meta.get("mean_settings")
        mean_norm = None if mean is None else normalise(np.asarray(mean, float))

        lo, hi = (estimate_bounds(ctx, cfg.correct_drop, cfg.correct_rise) if trial.done is not None
                  else estimate_bounds(ctx, 0))

        body = subject_body(ctx) if cfg.ipg_body else None
        lik = bundle.posterior if cfg.posterior else None
        rated = rated_visits(ctx) if lik is not None else []
        if lik is not None:
            sd = cfg.posterior_sd if cfg.posterior_sd is not None else lik.sd
            sd = 1.0 if sd is None else sd

        if cfg.aim not in ("gap", "rating") or cfg.aim_fallback not in ("rules", "stop"):
            raise ValueError(f"unknown aim {cfg.aim!r} or aim_fallback {cfg.aim_fallback!r}")
        by_rating = cfg.aim == "rating" and lik is not None
        stop_bare = by_rating and cfg.aim_fallback == "stop"

        def toward(ipg: IpgModel | None, g: np.ndarray) -> Candidate | None:
            if not cfg.target or ipg is None:
                return None
            prior = pooled_ipg(ipg, m.scale, ctx, cfg.ipg_pool, cfg.ipg_best, body)

            def by_expected_rating() -> Candidate | None:  # round 9
                aim_sd = lik.sd if cfg.aim_sd is None else cfg.aim_sd
                cand, _ = expected_rating_step(lik, denormalise(prior),
                                               1.0 if aim_sd is None else aim_sd, rated, current,
                                               cands, min_gain=cfg.aim_min_gain,
                                               step_cost=cfg.step_cost)
                return cand

            if by_rating and cfg.aim_near <= 0:
                return by_expected_rating()
            est = prior
            if lik is not None and rated:  # round 6: the posterior MAP given the trial's ratings
                est = normalise(posterior_ipg(lik, denormalise(est), sd, rated,
                                              weight=cfg.posterior_weight))
            strict = np.isfinite(lo) | np.isfinite(hi)
            if strict.any():
                est = normalise(np.clip(denormalise(est), lo, hi))
            if by_rating and np.max(np.abs(denormalise(est) - current) / SETTING_STEPS) < cfg.aim_near:
                return by_expected_rating()  # near the estimate: the ratings' view decides
            return target_step(est, current, cfg, cands, g, mean_norm, strict)

        main_ipg = bundle.ipg
        if cfg.target_bagged and main_ipg is not None and bundle.members:
            main_ipg = MedianIpg([main_ipg] + [mem.ipg for mem in bundle.members if mem.ipg])
        aim = toward(main_ipg, g_main)
        best, reason, gains = _decide(r_now, g_main, cfg, rstar, cands, trial, aim, stop_bare)
        target = bundle.meta.get("mean_settings")
        if (best is None and reason == "converged" and trial.done is not None
                and not np.all(trial.done) and cfg.stuck_fallback == "mean_reversion"
                and target is not None):
            best = mean_reversion_step(current, np.asarray(target, float), cands)
        mine = None if best is None else (best[0], best[1])
        confidence = None
        if self.ensemble and evals:
            choices = []
            for mem, (r_m, g_m) in zip(bundle.members, evals, strict=True):
                b, _, _ = _decide(r_m, g_m, cfg, rstar, cands, trial,
                                  toward(mem.ipg if bundle.ipg is not None else None, g_m), stop_bare)
                choices.append(None if b is None else (b[0], b[1]))
            confidence = float(np.mean([c == mine for c in choices]))
            if (best is not None and best is not trial.revert and confidence < cfg.unsure_below
                    and cfg.unsure_fallback == "mean_reversion" and target is not None):
                alt = mean_reversion_step(current, np.asarray(target, float), cands)
                if alt is not None:
                    best, mine = alt, (alt[0], alt[1])
                    confidence = float(np.mean([c == mine for c in choices]))
        unsure = None if confidence is None else bool(confidence < cfg.unsure_below)
        if (unsure and best is not None and best is not trial.revert
                and (cfg.unsure_stop == "all" or (cfg.unsure_stop == "local" and best is not aim))):
            best, reason = None, "unsure"  # hand the choice to the clinician (stop, with reason)
        common = {"delta": gains, "current": current, "predicted_rewards": r_now,
                  "strategy": self.name, "model_version": m.version, "confidence": confidence,
                  "unsure": unsure}
        if best is None:
            return Recommendation(None, 0, True, proposed=current.copy(),
                                  reason="blocked" if reason == "step" else reason, **common)
        k, d, _n, u = best
        return Recommendation(SETTING_KEYS[k], int(d), False, proposed=u, reason="step", **common)
