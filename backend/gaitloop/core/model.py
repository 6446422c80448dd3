"""A trained method: scaler + four reward models + steady-state model + hyperparameters.

``train_model`` is Algorithm 1 (training) of the paper; ``TrainedModel.recommend`` is one step of
its online part. ``to_dict`` / ``from_dict`` give a JSON-serialisable, lossless form (floats are
written with ``float.__repr__`` precision through ``tolist``): the typed stored form
:data:`STORED_MODEL` (format :data:`FORMAT_VERSION`, :mod:`gaitloop.core.stored`), which refuses
unknown keys at any depth and another format version.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import ConfigDict, Field

from .control import Bounds, Recommendation, recommend
from .dataset import Dataset
from .fitting import Progress, fit_rewards, fitter_for, unique_conditions
from .forward.bundle import StoredBundle
from .hyperparameters import Hyperparameters
from .phases import PHASES
from .reward import RewardFitter, RewardModel
from .scaling import Scaler
from .settings import normalise
from .steady_state import SteadyStateModel, fit_steady_state
from .stored import OMIT_NONE, STORED_CONFIG, StoredForm, Versioned

__all__ = ["FORMAT_VERSION", "STORED_MODEL", "Hyperparameters", "Progress", "TrainedModel",
           "fit_parts", "fit_rewards", "fit_steady", "fitter_for", "train_model",
           "unique_conditions"]

FORMAT_VERSION = 1
"""Version of a stored trained model (``models.parameters``); a stored model without a
``format`` key is read as this version."""

_FITTERS: list[dict[int, RewardFitter]] = [{} for _ in range(2)]  # one cache per thread slot
_FITTER_LOCK = threading.Lock()


@dataclass(frozen=True)
class TrainedModel:
    """Everything needed to recommend from raw features.

    Attributes:
        scaler: z-score of the (4, 12) raw features.
        rewards: 4 RewardModels, PHASES order, on scaled features.
        steady_state: M (7 × 48), c (7) on stacked scaled features → normalised settings.
        hyper: the hyperparameters used.
        meta: training metadata (n_samples, n_conditions, subjects, raters, trained_at,
            seconds, version when assigned by a service).
        metrics: training-set diagnostics (per-phase training objective and accuracy).
        forward: the ``forward`` strategy's :class:`~gaitloop.core.forward.ForwardBundle`
            (forward model, configuration, IPG estimator and likelihood, bootstrap ensemble), or
            None for a model trained without it.
    """

    __pydantic_config__: ClassVar[ConfigDict] = STORED_CONFIG

    scaler: Scaler
    rewards: Annotated[tuple[RewardModel, ...],
                       Field(min_length=len(PHASES), max_length=len(PHASES))]
    steady_state: SteadyStateModel
    hyper: Hyperparameters
    meta: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    forward: Annotated[StoredBundle | None, OMIT_NONE] = None

    @property
    def version(self) -> str | None:
        v = self.meta.get("version")
        return None if v is None else str(v)

    def scale(self, features_raw: np.ndarray) -> np.ndarray:
        """Raw (4, 12) → scaled (4, 12) (or (N, 4, 12) → (N, 4, 12))."""
        return self.scaler.transform(features_raw)

    def predicted_rewards(self, features_raw: np.ndarray) -> np.ndarray:
        """(4,) r_j(x_j) for raw (4, 12) features."""
        x = self.scale(features_raw)
        return np.array([float(rm.value(x[j])) for j, rm in enumerate(self.rewards)])

    def recommend(
        self,
        features_raw: np.ndarray,
        settings: Mapping[str, float] | Sequence[float] | np.ndarray,
        *,
        locked: Iterable[str] = (),
        bounds: Bounds | None = None,
    ) -> Recommendation:
        """Scale raw (4, 12) features and apply the paper law (``control.recommend``)."""
        x = np.asarray(features_raw, dtype=float)
        if x.shape != (len(PHASES), self.rewards[0].n_features):
            raise ValueError(f"features must have shape (4, {self.rewards[0].n_features}), got {x.shape}")
        return recommend(
            self.rewards,
            self.steady_state,
            self.scale(x),
            settings,
            alpha=self.hyper.alpha,
            beta=self.hyper.beta,
            locked=locked,
            bounds=bounds,
            model_version=self.version,
        )

    def to_dict(self) -> dict[str, Any]:
        """The stored form: {"format": FORMAT_VERSION, "scaler", "rewards", "steady_state",
        "hyper", "meta", "metrics"} and "forward" when there is a bundle."""
        return STORED_MODEL.dump(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TrainedModel:
        """Read a stored model; another format version, unknown keys at any depth or missing
        parts are refused (:class:`~gaitloop.core.stored.StoredFormatError`, a ValueError)."""
        return STORED_MODEL.load(d)


STORED_MODEL: StoredForm[TrainedModel] = StoredForm(
    Annotated[TrainedModel, Versioned(FORMAT_VERSION, "model", ": train a new model version",
                                      missing_ok=True)],
    "model")


def fit_steady(dataset: Dataset, X: np.ndarray, hyper: Hyperparameters) -> SteadyStateModel:
    """Eq. (7) on one row per condition of scaled X (N, 4, 12)."""
    rows = unique_conditions(dataset)
    return fit_steady_state(
        X[rows].reshape(rows.size, -1), normalise(dataset.settings[rows]), l1=hyper.l1_steady
    )


def fit_parts(
    dataset: Dataset,
    hyper: Hyperparameters,
    *,
    fitters: dict[int, RewardFitter] | None = None,
    progress: Progress | None = None,
    threads: int = 1,
) -> tuple[Scaler, tuple[RewardModel, ...], SteadyStateModel]:
    """Fit scaler, 4 reward models and the steady state on ``dataset``.

    ``fitters`` caches compiled problems by S across calls; by default a process-wide cache is
    used, so retraining on data of a similar size re-solves an already compiled problem.
    ``threads`` > 1 fits the phases on that many threads (Clarabel releases the GIL while it
    solves), each with its own compiled problem; only with the process-wide cache.
    """
    scaler = Scaler.fit(dataset.features)
    X = scaler.transform(dataset.features)
    n_threads = max(1, min(int(threads), len(PHASES))) if fitters is None else 1
    with _FITTER_LOCK:  # a compiled problem holds mutable Parameters: one training at a time
        slots = [fitters] if fitters is not None else _FITTERS[:n_threads]
        chosen = []
        for cache in slots:
            if fitters is None and len(cache) > 4:
                cache.clear()
            f = fitter_for(cache, hyper.levels, X.shape[2], len(dataset), hyper.eps)
            if f.capacity > 2 * len(dataset):  # do not pad a small data set into a huge problem
                f = RewardFitter(X.shape[2], hyper.levels, len(dataset), eps=hyper.eps)
            chosen.append(f)
        if len(chosen) == 1:
            rewards = fit_rewards(X, dataset.ratings, hyper, chosen[0], progress)
        else:
            if progress:
                progress(0.0, f"fitting the reward models on {len(chosen)} threads")
            groups = [list(range(len(PHASES)))[k :: len(chosen)] for k in range(len(chosen))]

            def run(k: int) -> list[tuple[int, RewardModel]]:
                return [
                    (j, chosen[k].fit(X[:, j], dataset.ratings[:, j],
                                      l1_quadratic=hyper.l1_quadratic, l1_linear=hyper.l1_linear))
                    for j in groups[k]
                ]

            with ThreadPoolExecutor(len(chosen)) as pool:
                done = [pair for part in pool.map(run, range(len(chosen))) for pair in part]
            rewards = tuple(rm for _, rm in sorted(done, key=lambda p: p[0]))
    if progress:
        progress(4 / 5, "fitting the steady-state model")
    return scaler, rewards, fit_steady(dataset, X, hyper)


def train_model(
    dataset: Dataset,
    hyper: Hyperparameters | None = None,
    *,
    progress: Progress | None = None,
    threads: int | None = None,
) -> TrainedModel:
    """Train the method on all rows of ``dataset``.

    Reward models use every rating sample (both raters of a condition); the scaler too; the
    steady-state model uses one row per condition. ``progress(fraction, message)`` is called
    with fractions in [0, 1], ending with 1.0, always from the calling thread. ``threads``:
    reward fits in parallel (default: 2 when the machine has ≥ 2 CPUs, else 1).

    Raises:
        RewardFitError / SteadyStateFitError on unusable data (e.g. one rating level only).
    """
    hyper = hyper or Hyperparameters()
    t0 = time.perf_counter()
    if threads is None:
        threads = 2 if (os.cpu_count() or 1) >= 2 else 1
    scaler, rewards, steady = fit_parts(dataset, hyper, progress=progress, threads=threads)
    X = scaler.transform(dataset.features)
    metrics: dict[str, Any] = {}
    for j, (phase, rm) in enumerate(zip(PHASES, rewards, strict=True)):
        pred = np.asarray(rm.value(X[:, j]))
        target = np.where(dataset.ratings[:, j] >= 3, 2, 1) if hyper.levels == 2 else dataset.ratings[:, j]
        metrics[phase.value] = {
            "objective": rm.objective,
            "train_accuracy": float(np.mean(np.clip(np.rint(pred), 1, hyper.levels) == target)),
        }
    meta = {
        "n_samples": len(dataset),
        "n_conditions": int(unique_conditions(dataset).size),
        "subjects": dataset.subjects(),
        "raters": sorted(set(dataset.rater.tolist())),
        "trained_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "seconds": round(time.perf_counter() - t0, 4),
    }
    if progress:
        progress(1.0, "done")
    return TrainedModel(scaler, rewards, steady, hyper, meta, metrics)
