"""The trained parts of the forward-sensitivity strategy (issue 9): the forward model of scaled
features from settings, the strategy's configuration, ensemble members, the stored bundle, and
:func:`train_forward`. The strategy itself is :mod:`gaitloop.core.forward`.

Per phase, fitted on the data-collection study (one row per condition)::

    x_i = a_subject(i) + J0 (s̃_i − s̃_ref) + Q (s̃_i − s̃_ref)²        (48 scaled features)

with subject fixed effects a (removed by within-subject centring: the subject's own gait is unknown
at test time and comes from the anchoring measurement), a linear term J0 (48 × 7) and a
per-setting quadratic term Q (48 × 7); Table VIII varies settings one (or two) at a time, so cross
terms are not identifiable and are not fitted. Ridge penalty ``l2`` on standardised columns.
J(s̃) = J0 + 2 Q diag(s̃ − s̃_ref) = ∂x/∂s̃ (the paper's Remark 1 allows any steady-state model).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from .ipg_model import IpgModel, fit_ipg
from .ipg_posterior import RatingLikelihood, cross_fitted_sd, fit_rating_likelihood
from .reward import RewardModel
from .settings import N_SETTINGS, SETTING_STEPS, denormalise, normalise

__all__ = ["ForwardBundle", "ForwardConfig", "ForwardMember", "ForwardModel", "fit_forward",
           "ridge_within", "train_forward"]


@dataclass(frozen=True)
class ForwardModel:
    """x ≈ a_subject + J0 (s̃ − ref) + Q (s̃ − ref)² on stacked scaled features (48)."""

    ref: np.ndarray  # (7,) normalised reference settings
    J0: np.ndarray  # (48, 7)
    Q: np.ndarray  # (48, 7)
    l2: float = 1.0
    r2: float | None = None  # within-subject R² on the training data (diagnostic)

    def f(self, s_norm: np.ndarray) -> np.ndarray:
        d = np.asarray(s_norm, dtype=float) - self.ref
        return d @ self.J0.T + (d * d) @ self.Q.T

    def jacobian(self, s_norm: np.ndarray) -> np.ndarray:
        """∂x/∂s̃ at s̃: (48, 7)."""
        d = np.asarray(s_norm, dtype=float) - self.ref
        return self.J0 + 2.0 * self.Q * d[None, :]

    def predict_from(self, x_now: np.ndarray, s_now: np.ndarray, s_new: np.ndarray) -> np.ndarray:
        """Anchored prediction: x_now (48,) + f(s_new) − f(s_now)."""
        return np.asarray(x_now).reshape(-1) + self.f(s_new) - self.f(s_now)

    def to_dict(self) -> dict[str, Any]:
        return {"ref": self.ref.tolist(), "J0": self.J0.tolist(), "Q": self.Q.tolist(),
                "l2": float(self.l2), "r2": self.r2}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ForwardModel:
        return cls(np.asarray(d["ref"], float), np.asarray(d["J0"], float),
                   np.asarray(d["Q"], float), float(d.get("l2", 1.0)), d.get("r2"))


def ridge_within(
    Z: np.ndarray, X: np.ndarray, subject: Sequence[str] | np.ndarray, penalty: np.ndarray
) -> tuple[np.ndarray, float]:
    """Ridge regression of X on Z with subject fixed effects (within-subject centring of both),
    shared by the forward models (this one and ``core.forward_cross``).

    Args:
        Z: (N, p) design; X: (N, q) targets; subject: (N,) group labels.
        penalty: (p,) ridge penalty per column on the standardised centred design, relative to
            N and × 1e-2.

    Returns:
        (B (p, q) coefficients on the unstandardised design, within-subject R² of the fit).
    """
    subj = np.asarray(subject)
    Zc, Xc = np.array(Z, dtype=float), np.array(X, dtype=float)
    for code in np.unique(subj):
        m = subj == code
        Zc[m] -= Zc[m].mean(axis=0)
        Xc[m] -= Xc[m].mean(axis=0)
    sd = Zc.std(axis=0)
    sd[sd < 1e-12] = 1.0
    Zs = Zc / sd
    gram = Zs.T @ Zs + np.diag(np.asarray(penalty, float) * Zs.shape[0] * 1e-2)
    B = np.linalg.solve(gram, Zs.T @ Xc) / sd[:, None]
    resid = Xc - Zc @ B
    return B, float(1.0 - (resid**2).sum() / max((Xc**2).sum(), 1e-12))


def fit_forward(
    X: np.ndarray, s_norm: np.ndarray, subject: Sequence[str], *, l2: float = 1.0
) -> ForwardModel:
    """Ridge fit of the forward model with subject fixed effects.

    Args:
        X: (N, 48) stacked scaled features, one row per condition.
        s_norm: (N, 7) normalised settings.
        subject: (N,) subject codes (the fixed effects).
        l2: ridge penalty on standardised design columns (relative to N).
    """
    X = np.asarray(X, dtype=float).reshape(len(s_norm), -1)
    S = np.asarray(s_norm, dtype=float)
    ref = S.mean(axis=0)
    D = S - ref
    Z = np.hstack([D, D * D])
    B, r2 = ridge_within(Z, X, subject, np.full(Z.shape[1], float(l2)))  # B: (14, 48)
    return ForwardModel(ref, B[:N_SETTINGS].T.copy(), B[N_SETTINGS:].T.copy(), float(l2), r2)


@dataclass(frozen=True)
class ForwardConfig:
    """Tunable choices of the forward strategy (see module docstring)."""

    margin: float = 0.1
    min_gain: float = 0.05
    cap: float = 0.25
    step_cost: float = 0.02
    max_steps: tuple[int, ...] = (2, 2, 2, 2, 2, 2, 3)  # per setting, SETTINGS order; BWS 3 × 5 kg
    min_steps: tuple[int, ...] = (1, 1, 1, 1, 1, 1, 2)  # BWS: at least 10 kg or not at all
    unsure_below: float = 0.6
    l2: float = 1.0
    bagging: bool = False  # choose on the mean over the main model and the members
    # when the ensemble is unsure of a proposed step: "none" (propose it, flagged unsure) or
    # "mean_reversion" (propose the step towards the training population's mean IPG instead)
    unsure_fallback: str = "none"
    # per-subject adaptation from the trial's ratings (core.forward_adapt); inert without ratings
    adapt: bool = True
    stop_when_rated: bool = True  # stop when the therapist rated all four phases 3
    revert_drop: int = 0  # undo the last step when the ratings sum fell by ≥ this (0: never)
    no_revisit: bool = True  # never propose settings already visited in this trial
    offset_prior: float = 2.0  # shrinkage of the per-phase reward offset (pseudo-visits)
    keep_weight: float = 1.0  # penalty per unit of predicted drop of a phase rated 3
    # when no candidate gains ≥ min_gain but the ratings are not all 3: "stop" or "mean_reversion"
    stuck_fallback: str = "stop"
    # min_gain while the ratings say "not yet": −1 keeps searching locally (best unvisited step)
    min_gain_rated: float = -1.0
    # subject-IPG estimate (core.ipg_model), pooled over the trial's visits: step towards it
    # first (largest gap in grid steps, up to max_steps), the reward utility once within
    # ``target_tol`` grid steps of it in every setting; off, or without an estimator: utility only
    target: bool = True
    target_tol: float = 0.5
    ipg_l2: float = 1.0
    # round 4: the IPG estimate with the subject's height and mass as regressors (the bundle's
    # estimator fitted with them, ``IpgModel.body``) when the context carries both; without
    # them, or for a bundle fitted without them, the estimator without covariates (default on
    # since round 4: training folds 82.5 vs 79.7 % reached, docs/recommender.md)
    ipg_body: bool = True
    ipg_pool: int = 2  # pool the estimates of the last k visits (0: all visits of the trial)
    ipg_best: int = 0  # instead pool the k best-rated visits (0: off)
    target_weight: tuple[float, ...] = (1.0,) * 7  # shrink the estimate to the population mean
    target_veto: float | None = None  # skip target steps whose utility gain is below −veto
    target_bagged: bool = False  # the median of the main and the members' estimates
    # ratings-based correction of the IPG estimate (core.forward_adapt.estimate_bounds): a
    # single-setting step after which the ratings sum fell by ≥ correct_drop bounds the estimate
    # of that setting by where the step started (0: off); with correct_rise > 0 a rise by ≥ it
    # bounds it from the other side (the step is accepted)
    correct_drop: int = 0
    correct_rise: int = 0
    # when the ensemble is unsure (confidence < unsure_below) of a proposed step: "none" (propose
    # it, flagged), "local" (stop with reason "unsure" instead of a local-search step), "all"
    # (also instead of a step towards the IPG estimate); reverts are always proposed
    unsure_stop: str = "none"
    # walk back to the trial's best-rated visit (one setting per adaptation) while the current
    # ratings sum is ≥ return_drop below the best one (0: off)
    return_drop: int = 0
    # round 6 (core.ipg_posterior): replace the pooled IPG estimate by its posterior MAP given
    # every rated visit of the trial (prior N(estimate, posterior_sd²) per setting, in grid
    # steps; None: the cross-fitted sd stored with the bundle's likelihood); needs a bundle
    # with ``posterior`` (off, or without it: the pooled estimate, as before round 6)
    posterior: bool = True  # default on since round 6 (training folds 90.8 vs 84.5 % reached)
    posterior_sd: float | None = 0.5  # grid steps; None: the estimator's cross-fitted error
    posterior_weight: float = 1.0  # weight of the ratings' log-likelihood (1: as fitted)
    # round 7 (issue 9, H1/H2): a setting whose estimated gap |estimate − current| in grid steps
    # is below this minimum (scalar, or one per setting in SETTINGS order, e.g. BWS only) is not a
    # target; when no setting qualifies the utility / local-search / stop rules decide (0: off)
    target_min_gap: float | tuple[float, ...] = 0.0
    # round 9 (core.forward_expected): how the step towards the IPG is chosen. "gap": the
    # setting with the largest estimated gap (rounds 1–8); "rating": the candidate with the
    # largest posterior-expected gain of the ratings sum (needs the bundle's likelihood and
    # ``posterior``; without them "gap"). ``aim_sd`` is the prior sd of that expectation (grid
    # steps; None: the estimator's cross-fitted sd), ``aim_min_gain`` the gain (ratings-sum
    # points) a candidate needs; below it ``aim_fallback`` "rules" leaves the choice to the
    # utility and local-search rules, "stop" stops.
    # With ``aim_near`` > 0 the "rating" rule applies only once every estimated gap (posterior
    # MAP) is below ``aim_near`` grid steps, the "gap" rule before that.
    aim: str = "gap"
    aim_sd: float | None = None
    aim_min_gain: float = 0.05
    aim_fallback: str = "rules"
    aim_near: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["max_steps"], d["min_steps"] = list(self.max_steps), list(self.min_steps)
        d["target_weight"] = list(self.target_weight)
        if isinstance(self.target_min_gap, tuple):
            d["target_min_gap"] = list(self.target_min_gap)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ForwardConfig:
        kw = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        for k in ("max_steps", "min_steps"):
            if k in kw:
                kw[k] = tuple(int(v) for v in kw[k])
        if "target_weight" in kw:
            kw["target_weight"] = tuple(float(v) for v in kw["target_weight"])
        if "target_min_gap" in kw:
            g = kw["target_min_gap"]
            kw["target_min_gap"] = (tuple(float(v) for v in g) if isinstance(g, (list, tuple))
                                    else float(g))
        return cls(**kw)


@dataclass(frozen=True)
class ForwardMember:
    """One model of the ensemble: reward models + forward model on the shared scaler."""

    rewards: tuple[RewardModel, ...]
    forward: ForwardModel
    ipg: IpgModel | None = None

    def to_dict(self) -> dict[str, Any]:
        d = {"rewards": [r.to_dict() for r in self.rewards], "forward": self.forward.to_dict()}
        if self.ipg is not None:
            d["ipg"] = self.ipg.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ForwardMember:
        return cls(tuple(RewardModel.from_dict(r) for r in d["rewards"]),
                   ForwardModel.from_dict(d["forward"]),
                   None if d.get("ipg") is None else IpgModel.from_dict(d["ipg"]))


@dataclass(frozen=True)
class ForwardBundle:
    """What the forward strategy stores in a TrainedModel (``TrainedModel.forward``)."""

    forward: ForwardModel
    config: ForwardConfig = field(default_factory=ForwardConfig)
    members: tuple[ForwardMember, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)
    rewards: tuple[RewardModel, ...] | None = None  # own reward models (None: the model's)
    levels: int | None = None  # their rating scale S (None: the model's)
    ipg: IpgModel | None = None  # the subject-IPG estimator (None: bundles stored before it)
    # round 6: ratings-vs-deviation likelihood of the IPG posterior (None: bundles stored before)
    posterior: RatingLikelihood | None = None

    def to_dict(self) -> dict[str, Any]:
        d = {"forward": self.forward.to_dict(), "config": self.config.to_dict(),
             "members": [m.to_dict() for m in self.members], "meta": dict(self.meta),
             "rewards": None if self.rewards is None else [r.to_dict() for r in self.rewards],
             "levels": self.levels}
        if self.ipg is not None:
            d["ipg"] = self.ipg.to_dict()
        if self.posterior is not None:
            d["posterior"] = self.posterior.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ForwardBundle:
        rw = d.get("rewards")
        return cls(ForwardModel.from_dict(d["forward"]), ForwardConfig.from_dict(d.get("config", {})),
                   tuple(ForwardMember.from_dict(m) for m in d.get("members", [])),
                   dict(d.get("meta", {})),
                   None if rw is None else tuple(RewardModel.from_dict(r) for r in rw),
                   None if d.get("levels") is None else int(d["levels"]),
                   None if d.get("ipg") is None else IpgModel.from_dict(d["ipg"]),
                   None if d.get("posterior") is None
                   else RatingLikelihood.from_dict(d["posterior"]))


def train_forward(
    dataset: Any,
    model: Any,
    *,
    members: int = 8,
    seed: int = 0,
    config: ForwardConfig | None = None,
    levels: int | None = 3,
) -> Any:
    """``model`` (a TrainedModel from ``train_model`` on ``dataset``) with a forward bundle:
    the forward model on all subjects and ``members`` bootstrap-over-subjects members (reward
    models refitted on the resampled subjects with the same scaler and hyperparameters).

    ``levels``: rating scale S of the strategy's reward models (default 3: on the simulated study
    the S = 2 reward models of HS and TO collapse to constants, docs/recommender.md); None uses
    the model's own reward models and S. When every subject of ``dataset`` has anthropometrics
    (height, mass), the IPG estimators are fitted with them as well (``IpgModel.body``; used
    when ``config.ipg_body``)."""
    from .model import fit_rewards, fitter_for, unique_conditions

    config = config or ForwardConfig()
    X = model.scale(dataset.features)
    rows = unique_conditions(dataset)

    hyper = model.hyper if levels is None else replace(model.hyper, levels=int(levels))
    cache: dict[int, Any] = {}
    own = None
    if levels is not None and int(levels) != model.hyper.levels:
        f0 = fitter_for(cache, hyper.levels, X.shape[2], len(dataset), hyper.eps)
        own = tuple(fit_rewards(X, dataset.ratings, hyper, f0))
    main = fit_forward(X[rows].reshape(rows.size, -1), normalise(dataset.settings[rows]),
                       dataset.subject[rows], l2=config.l2)
    P = normalise(dataset.physiological_of_rows())
    body = getattr(dataset, "anthropometrics_of_rows", lambda: None)()  # (N, 2) or None

    def ipg_of(r: np.ndarray) -> IpgModel:
        return fit_ipg(X[r].reshape(r.size, -1), normalise(dataset.settings[r]), P[r],
                       l2=config.ipg_l2, body=None if body is None else body[r])
    rng = np.random.default_rng(np.random.SeedSequence([seed, 909]))
    subjects = np.unique(dataset.subject)
    out = []
    for _ in range(members):
        pick = rng.choice(subjects, subjects.size, replace=True)
        idx = np.concatenate([np.flatnonzero(dataset.subject == s) for s in pick])
        # forward fit: relabel duplicated subjects so each copy is its own fixed effect
        r_idx = np.concatenate([np.intersect1d(np.flatnonzero(dataset.subject == s), rows)
                                for s in pick])
        labels = np.concatenate([[f"{s}#{i}"] * np.intersect1d(np.flatnonzero(dataset.subject == s),
                                                              rows).size for i, s in enumerate(pick)])
        fwd = fit_forward(X[r_idx].reshape(r_idx.size, -1), normalise(dataset.settings[r_idx]),
                          labels, l2=config.l2)
        fitter = fitter_for(cache, hyper.levels, X.shape[2], idx.size, hyper.eps)
        rw = fit_rewards(X[idx], dataset.ratings[idx], hyper, fitter)
        out.append(ForwardMember(tuple(rw), fwd, ipg_of(r_idx)))
    _, first = np.unique(dataset.subject, return_index=True)
    mean_ipg = dataset.physiological_of_rows()[first].mean(axis=0)
    lik = fit_rating_likelihood(dataset.settings, dataset.physiological_of_rows(), dataset.ratings,
                                sd=_held_out_sd(dataset, X, rows, ipg_of, P, body))
    bundle = ForwardBundle(main, config, tuple(out), {"members": members, "seed": seed,
                                                     "forward_r2": main.r2,
                                                     "mean_settings": mean_ipg.tolist()},
                           own, None if own is None else hyper.levels, ipg_of(rows), lik)
    return replace(model, forward=bundle)


def _held_out_sd(dataset: Any, X: np.ndarray, rows: np.ndarray, ipg_of: Any, P: np.ndarray,
                 body: np.ndarray | None, folds: int = 5) -> np.ndarray:
    """Cross-fitted sd (7,) of the IPG estimator's error in grid steps: ``folds`` folds of
    subjects (sorted codes, round robin), each estimated by a model fitted on the others; one
    estimate per condition (row indices ``rows``; X (N, 4, 12) scaled features, P (N, 7)
    normalised IPG, ``body`` (N, 2) height and mass or None, as in :func:`train_forward`)."""
    codes = np.unique(dataset.subject[rows])
    errs = []
    for f in range(min(folds, codes.size)):
        out = np.isin(dataset.subject[rows], codes[f::folds])
        mdl: IpgModel = ipg_of(rows[~out])
        for r in rows[out]:
            est = mdl.predict(X[r].reshape(-1), normalise(dataset.settings[r]),
                              None if body is None else (float(body[r, 0]), float(body[r, 1])))
            errs.append((denormalise(est) - denormalise(P[r])) / SETTING_STEPS)
    return cross_fitted_sd(np.array(errs))
