"""What the forward strategy stores with a trained model, and how it is trained.

:class:`ForwardBundle` (``TrainedModel.forward``): the forward model (:mod:`.model`), the
configuration (:mod:`.config`), the subject-IPG estimator (:mod:`.ipg`), the ratings likelihood of
its posterior (:mod:`.posterior`), and an ensemble of bootstrap-over-subjects members for the
confidence. Stored as JSON with a ``format`` version (:data:`STORED_BUNDLE`, the typed stored
form of :mod:`gaitloop.core.stored`); a bundle of another format, or with keys this version does
not know, is refused (the model version must be retrained).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import Field, dataclass, field, replace
from typing import Annotated, Any, ClassVar, Protocol, TypeVar

import numpy as np
from pydantic import ConfigDict

from ..dataset import Dataset
from ..fitting import fit_rewards, fitter_for, unique_conditions
from ..hyperparameters import Hyperparameters
from ..reward import RewardFitter, RewardModel
from ..settings import normalise
from ..stored import STORED_CONFIG, Int, StoredForm, Versioned
from .config import ForwardConfig
from .ipg import IpgModel, fit_ipg
from .model import ForwardModel, fit_forward
from .posterior import RatingLikelihood, fit_rating_likelihood

__all__ = ["BUNDLE_FORMAT", "STORED_BUNDLE", "ForwardBundle", "ForwardMember", "StoredBundle",
           "TrainedLike", "train_forward"]

BUNDLE_FORMAT = 2
"""Version of the stored bundle: 2 is the shipped strategy (IPG estimator, likelihood and
ensemble members required; configuration without the research switches)."""


@dataclass(frozen=True)
class ForwardMember:
    """One model of the ensemble: reward models, forward model and IPG estimator, fitted on a
    bootstrap resample of the training subjects (the scaler is the trained model's)."""

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    rewards: tuple[RewardModel, ...]
    forward: ForwardModel
    ipg: IpgModel

    def to_dict(self) -> dict[str, Any]:
        """The stored form: {"rewards", "forward", "ipg"}."""
        return STORED_MEMBER.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ForwardMember:
        """Read the stored form; unknown keys are refused."""
        return STORED_MEMBER.load(d)


@dataclass(frozen=True)
class ForwardBundle:
    """The forward strategy's trained parts.

    Attributes:
        forward: the forward model on all training subjects.
        ipg: the subject-IPG estimator.
        posterior: the ratings-vs-deviation likelihood of the IPG posterior.
        config: the strategy's configuration.
        members: the bootstrap ensemble (empty: no confidence).
        meta: training metadata (members, seed, forward_r2).
        rewards: the strategy's own reward models when their rating scale differs from the
            trained model's (None: the model's).
        levels: their rating scale S (None: the model's).
    """

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    forward: ForwardModel
    ipg: IpgModel
    posterior: RatingLikelihood
    config: ForwardConfig = field(default_factory=ForwardConfig)
    members: tuple[ForwardMember, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)
    rewards: tuple[RewardModel, ...] | None = None
    levels: Int | None = None

    def to_dict(self) -> dict[str, Any]:
        """The stored form: {"format": BUNDLE_FORMAT, "forward", "ipg", "posterior", "config",
        "members", "meta", "rewards", "levels"}."""
        return STORED_BUNDLE.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ForwardBundle:
        """Read the stored form; another format, or unknown keys anywhere in it, are refused
        (:class:`~gaitloop.core.stored.StoredFormatError`, a ValueError)."""
        return STORED_BUNDLE.load(d)


StoredBundle = Annotated[ForwardBundle, Versioned(BUNDLE_FORMAT, "forward model",
                                                  ": retrain the model version")]
"""A forward bundle with its format version, as stored (also inside a trained model)."""
STORED_MEMBER: StoredForm[ForwardMember] = StoredForm(ForwardMember, "forward ensemble member")
STORED_BUNDLE: StoredForm[ForwardBundle] = StoredForm(StoredBundle, "forward model")


class TrainedLike(Protocol):
    """What the forward strategy reads of a trained model (:class:`gaitloop.core.model.
    TrainedModel`, which holds the bundle and so cannot be imported here): a dataclass."""

    __dataclass_fields__: ClassVar[dict[str, Field[Any]]]

    @property
    def hyper(self) -> Hyperparameters: ...

    @property
    def rewards(self) -> tuple[RewardModel, ...]: ...

    @property
    def forward(self) -> ForwardBundle | None: ...

    @property
    def version(self) -> str | None: ...

    def scale(self, features_raw: np.ndarray) -> np.ndarray: ...


M = TypeVar("M", bound=TrainedLike)


def train_forward(
    dataset: Dataset,
    model: M,
    *,
    members: int = 8,
    seed: int = 0,
    config: ForwardConfig | None = None,
    levels: int | None = 3,
) -> M:
    """``model`` (a TrainedModel from ``train_model`` on ``dataset``) with a forward bundle:
    the forward model and IPG estimator on all subjects, the ratings likelihood, and ``members``
    bootstrap-over-subjects members (reward models refitted on the resampled subjects with the
    same scaler and hyperparameters).

    ``levels``: rating scale S of the strategy's reward models (default 3: on the simulated study
    the S = 2 reward models of HS and TO collapse to constants, docs/recommender.md); None uses
    the model's own reward models and S. When every subject of ``dataset`` has anthropometrics
    (height, mass), the IPG estimators are fitted with them as well (``IpgModel.body``)."""
    config = config or ForwardConfig()
    X = model.scale(dataset.features)
    rows = unique_conditions(dataset)

    hyper = model.hyper if levels is None else replace(model.hyper, levels=int(levels))
    cache: dict[int, RewardFitter] = {}
    own = None
    if levels is not None and int(levels) != model.hyper.levels:
        f0 = fitter_for(cache, hyper.levels, X.shape[2], len(dataset), hyper.eps)
        own = tuple(fit_rewards(X, dataset.ratings, hyper, f0))
    main = fit_forward(X[rows].reshape(rows.size, -1), normalise(dataset.settings[rows]),
                       dataset.subject[rows], l2=config.l2)
    P = normalise(dataset.physiological_of_rows())
    body = dataset.anthropometrics_of_rows()  # (N, 2) or None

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
        per = [np.intersect1d(np.flatnonzero(dataset.subject == s), rows) for s in pick]
        r_idx = np.concatenate(per)
        labels = np.concatenate([[f"{s}#{i}"] * p.size for i, (s, p) in enumerate(zip(pick, per, strict=True))])
        fwd = fit_forward(X[r_idx].reshape(r_idx.size, -1), normalise(dataset.settings[r_idx]),
                          labels, l2=config.l2)
        fitter = fitter_for(cache, hyper.levels, X.shape[2], idx.size, hyper.eps)
        rw = fit_rewards(X[idx], dataset.ratings[idx], hyper, fitter)
        out.append(ForwardMember(tuple(rw), fwd, ipg_of(r_idx)))
    lik = fit_rating_likelihood(dataset.settings, dataset.physiological_of_rows(), dataset.ratings)
    bundle = ForwardBundle(main, ipg_of(rows), lik, config, tuple(out),
                           {"members": members, "seed": seed, "forward_r2": main.r2},
                           own, None if own is None else hyper.levels)
    return replace(model, forward=bundle)
