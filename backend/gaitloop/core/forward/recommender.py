"""The forward-sensitivity strategy (``forward``): invert through x(s), not through s ≈ Mx.

Online, the forward model (:mod:`.model`) is **anchored at the current measurement**: a candidate
move s → s' predicts x' = x_now + f(s') − f(s) (f without the subject term), so the subject's own
offsets come from the measurement, not from the population. The reward models r_j of the paper
evaluate x' (:mod:`.utility`); the first-order view Δr ≈ ∇r(x)ᵀ J Δs̃ is what
``Recommendation.delta`` reports per setting (the best signed gain of a move of that setting).

One recommendation is three parts:

* **estimate** — what the trial says: the candidate moves (:mod:`.moves`: every unlocked setting,
  both directions, ``min_steps``..``max_steps`` grid steps, none back to a setting visited in this
  trial, so no move undoes a recent one), the phases rated 3, the trial's rated visits;
* **score** — per model (the main one and each ensemble member): the predicted rewards now
  (corrected by the subject's offsets when rated, :mod:`.adapt`), the utility gain of every
  candidate, and the step towards that model's IPG estimate (the pooled estimate of the last
  ``ipg_pool`` visits, the posterior MAP given the trial's ratings, :mod:`.posterior`);
* **decide** — stop ("rated_physiological") when the therapist rated all four phases 3; stop
  ("no_improvement") when ``patience`` rated walks in a row did not raise the ratings sum above
  its best so far; else the step towards the IPG estimate while a setting is more than
  ``target_tol`` grid steps from it; else, without the current walk's ratings, stop
  ("converged") when every phase's reward is ≥ r* + ``margin``; stop ("blocked") when nothing is
  feasible; else the candidate with the largest gain minus ``step_cost`` per extra grid step, or
  stop ("converged": the model sees nothing worth a step) when it does not exceed ``min_gain``
  (``min_gain_rated`` while the ratings say "not yet").

The stop reasons are those of :data:`gaitloop.core.protocol.STOP_REASONS`.

Confidence: every ensemble member decides on the same candidates; ``confidence`` is the share of
members that propose the same setting and direction (or also stop), ``unsure`` when it is below
``unsure_below``. An unsure proposal is still a step (flagged), for the clinician to judge.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..recommendation import Recommendation, StepContext
from ..reward import RewardModel
from ..settings import N_SETTINGS, SETTING_KEYS, as_array, denormalise, normalise
from .adapt import subject_offsets, visited, walks_without_improvement
from .bundle import ForwardBundle, TrainedLike
from .config import ForwardConfig
from .ipg import IpgModel
from .model import ForwardModel
from .moves import Candidate, candidates, pooled_ipg, subject_body, target_step
from .posterior import posterior_ipg, rated_visits
from .utility import boundary, gains, predicted_rewards

__all__ = ["Estimate", "ForwardRecommender", "Scored"]


@dataclass(frozen=True)
class _Parts:
    """One model of the strategy: reward models, forward model, IPG estimator."""

    rewards: Sequence[RewardModel]
    forward: ForwardModel
    ipg: IpgModel


@dataclass(frozen=True)
class Estimate:
    """What the trial says before any move is scored.

    Attributes:
        ctx: the step context (``locked`` as a frozenset).
        x48: (48,) stacked scaled features of the current measurement.
        current: (7,) physical settings now.
        done: (4,) bool, phases rated 3 now; None without the current walk's ratings.
        cands: the feasible candidate moves.
        rated: (settings (7,), ratings (4,)) of every rated visit of the trial.
        body: the subject's (height m, mass kg), or None.
        stale: rated walks in a row without a new best ratings sum (patience).
    """

    ctx: StepContext
    x48: np.ndarray
    current: np.ndarray
    done: np.ndarray | None
    cands: list[Candidate]
    rated: list[tuple[np.ndarray, np.ndarray]]
    body: tuple[float, float] | None
    stale: int


@dataclass(frozen=True)
class Scored:
    """One model's view of the candidates.

    Attributes:
        r_now: (4,) predicted rewards now, corrected by the subject's offsets when rated.
        gains: (n,) utility gain of each candidate.
        aim: the candidate towards this model's IPG estimate, or None within tolerance.
    """

    r_now: np.ndarray
    gains: np.ndarray
    aim: Candidate | None


class ForwardRecommender:
    """The forward-sensitivity strategy (``forward``) with ensemble confidence.

    Args:
        model: a trained model whose ``forward`` bundle is set (:func:`train_forward`); its
            scaler and reward models are used.
        config: overrides the bundle's configuration.
        ensemble: False skips the members (no confidence; faster).
    """

    name = "forward"

    def __init__(self, model: TrainedLike, config: ForwardConfig | None = None, *,
                 ensemble: bool = True) -> None:
        bundle = model.forward
        if bundle is None:
            raise ValueError("this model has no forward model (train it with train_forward)")
        self.model = model
        self.bundle: ForwardBundle = bundle
        self.config = config or bundle.config
        self.ensemble = ensemble
        self.levels = bundle.levels or model.hyper.levels
        self._main = _Parts(bundle.rewards or model.rewards, bundle.forward, bundle.ipg)
        self._members = [_Parts(m.rewards, m.forward, m.ipg) for m in bundle.members]

    def estimate(self, ctx: StepContext) -> Estimate:
        """The candidates and what the trial's ratings say (see module docstring)."""
        ctx = replace(ctx, locked=frozenset(ctx.locked))
        done = None if ctx.ratings is None else np.asarray(ctx.ratings) >= 3
        x48 = self.model.scale(np.asarray(ctx.features, dtype=float)).reshape(-1)
        return Estimate(ctx, x48, as_array(ctx.settings), done,
                        candidates(ctx, self.config, visited(ctx)), rated_visits(ctx),
                        subject_body(ctx), walks_without_improvement(ctx))

    def score(self, est: Estimate, parts: _Parts) -> Scored:
        """One model's corrected rewards, candidate gains and step towards its IPG estimate."""
        cfg, m = self.config, self.model
        r_now = predicted_rewards(parts.rewards, est.x48)
        s_now = normalise(est.current)
        xs = [parts.forward.predict_from(est.x48, s_now, normalise(c.proposed)) for c in est.cands]
        r_c = predicted_rewards(parts.rewards, np.stack(xs)) if xs else np.zeros((0, len(r_now)))
        offset = np.zeros(len(r_now))
        if est.done is not None:
            offset = subject_offsets(
                est.ctx, lambda f: predicted_rewards(parts.rewards, m.scale(f).reshape(-1)),
                self.levels, cfg.offset_prior)
        g = gains(r_now, r_c, cfg, boundary(self.levels), est.done, offset)
        ipg = pooled_ipg(parts.ipg, m.scale, est.ctx, cfg.ipg_pool, est.body)
        if est.rated:  # the posterior MAP given the trial's ratings
            ipg = normalise(posterior_ipg(self.bundle.posterior, denormalise(ipg), cfg.posterior_sd,
                                          est.rated))
        return Scored(r_now + offset, g, target_step(ipg, est.current, cfg, est.cands))

    def decide(self, est: Estimate, sc: Scored) -> tuple[Candidate | None, str]:
        """(the chosen move or None, reason: "step" or a stop reason, module docstring)."""
        cfg = self.config
        if est.done is not None and bool(np.all(est.done)):
            return None, "rated_physiological"
        if cfg.patience is not None and est.stale >= cfg.patience:
            return None, "no_improvement"
        if sc.aim is not None:
            return sc.aim, "step"
        rstar = boundary(self.levels)
        if est.done is None and np.all(sc.r_now >= rstar + cfg.margin):
            return None, "converged"
        if not est.cands:
            return None, "blocked"
        score = sc.gains - cfg.step_cost * (np.array([c.steps for c in est.cands]) - 1)
        i = int(np.argmax(score))
        if score[i] <= (cfg.min_gain if est.done is None else cfg.min_gain_rated):
            return None, "converged"
        return est.cands[i], "step"

    def recommend(self, ctx: StepContext) -> Recommendation:
        est = self.estimate(ctx)
        main = self.score(est, self._main)
        best, reason = self.decide(est, main)
        confidence = None
        if self.ensemble and self._members:
            mine = None if best is None else best.key
            votes = [self.decide(est, self.score(est, p))[0] for p in self._members]
            confidence = float(np.mean([(None if b is None else b.key) == mine for b in votes]))
        common: dict[str, Any] = {"delta": _per_setting(est.cands, main.gains), "current": est.current,
                  "predicted_rewards": main.r_now, "strategy": self.name,
                  "model_version": self.model.version, "confidence": confidence,
                  "unsure": None if confidence is None else bool(confidence < self.config.unsure_below)}
        if best is None:
            return Recommendation(None, 0, True, proposed=est.current.copy(), reason=reason, **common)
        return Recommendation(SETTING_KEYS[best.setting], int(best.direction), False,
                              proposed=best.proposed, reason="step", **common)


def _per_setting(cands: Sequence[Candidate], g: np.ndarray) -> np.ndarray:
    """The signed gain (7,) of each setting's best move by |gain| (0 where none)."""
    out = np.zeros(N_SETTINGS)
    for c, v in zip(cands, g, strict=True):
        if abs(v) > abs(out[c.setting]):
            out[c.setting] = c.direction * v
    return out
