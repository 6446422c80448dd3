"""A trained method: scaler + four reward models + steady-state model + hyperparameters.

``train_model`` is Algorithm 1 (training) of the paper; ``TrainedModel.recommend`` is one step of
its online part. ``to_dict`` / ``from_dict`` give a JSON-serialisable, lossless form (floats are
written with ``float.__repr__`` precision through ``tolist``).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .control import Bounds, Recommendation, recommend
from .dataset import Dataset
from .phases import PHASES
from .reward import RewardFitter, RewardModel
from .scaling import Scaler
from .settings import normalise
from .steady_state import SteadyStateModel, fit_steady_state

__all__ = ["FORMAT_VERSION", "Hyperparameters", "Progress", "TrainedModel", "train_model"]

Progress = Callable[[float, str], None]
FORMAT_VERSION = 1


@dataclass(frozen=True)
class Hyperparameters:
    """Hyperparameters of the method.

    The defaults were re-checked on the simulated 16-subject study with subject-held-out folds
    (``bench/tune_heldout.py``) and closed-loop trials on unseen virtual subjects
    (docs/method.md §7): S = 3, because with S = 2 the HS and TO reward models collapse to
    constants on held-out subjects and the closed loop reaches the target less often (31 % vs
    51 % of 100 trials); λ1 = λ2 = 1, λ3 = 10, α = 1, β = 0.03 kept (no candidate was better
    beyond noise; larger λ3 only scores higher by turning the law into mean reversion).

    Attributes:
        levels: S, 3 (ratings 1..3) or 2 (binary, as the paper's closed loop).
        l1_quadratic: λ1 of eq. (5) (elementwise L1 on W).
        l1_linear: λ2 of eq. (5) (L1 on w).
        l1_steady: λ3 of eq. (7) (L1 on M).
        alpha: gain α of eq. (6) (scaled-feature units per reward unit).
        beta: stopping threshold β on max |Δs̃| (fraction of a setting's range).
        eps: W ⪯ −εI margin.
    """

    levels: int = 3
    l1_quadratic: float = 1.0
    l1_linear: float = 1.0
    l1_steady: float = 10.0
    alpha: float = 1.0
    beta: float = 0.03
    eps: float = 1e-6

    def __post_init__(self) -> None:
        if self.levels not in (2, 3):
            raise ValueError(f"levels must be 2 or 3, got {self.levels!r}")
        for name in ("l1_quadratic", "l1_linear", "l1_steady", "beta"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number ≥ 0, got {v!r}")
        for name in ("alpha", "eps"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Hyperparameters:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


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
        forward: optional :class:`gaitloop.core.forward.ForwardBundle` (forward model, tuned
            configuration, bootstrap ensemble) for the ``forward`` strategy; models stored
            without it load with ``None``.
    """

    scaler: Scaler
    rewards: tuple[RewardModel, ...]
    steady_state: SteadyStateModel
    hyper: Hyperparameters
    meta: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)
    forward: Any = None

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
        out = {
            "format": FORMAT_VERSION,
            "scaler": self.scaler.to_dict(),
            "rewards": [rm.to_dict() for rm in self.rewards],
            "steady_state": self.steady_state.to_dict(),
            "hyper": self.hyper.to_dict(),
            "meta": dict(self.meta),
            "metrics": dict(self.metrics),
        }
        if self.forward is not None:  # optional key: older readers ignore it
            out["forward"] = self.forward.to_dict()
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TrainedModel:
        if int(d.get("format", FORMAT_VERSION)) != FORMAT_VERSION:
            raise ValueError(f"unsupported model format {d.get('format')!r}")
        rewards = tuple(RewardModel.from_dict(r) for r in d["rewards"])
        if len(rewards) != len(PHASES):
            raise ValueError(f"a model needs {len(PHASES)} reward models, got {len(rewards)}")
        forward = None
        if d.get("forward") is not None:
            from .forward import ForwardBundle

            forward = ForwardBundle.from_dict(d["forward"])
        return cls(
            scaler=Scaler.from_dict(d["scaler"]),
            rewards=rewards,
            steady_state=SteadyStateModel.from_dict(d["steady_state"]),
            hyper=Hyperparameters.from_dict(d["hyper"]),
            meta=dict(d.get("meta", {})),
            metrics=dict(d.get("metrics", {})),
            forward=forward,
        )


def unique_conditions(dataset: Dataset) -> np.ndarray:
    """Indices of the first row of each condition (steady-state data: one row per recording)."""
    _, first = np.unique(dataset.condition_keys(), return_index=True)
    return np.sort(first)


_FITTERS: list[dict[int, RewardFitter]] = [{} for _ in range(2)]  # one cache per thread slot
_FITTER_LOCK = threading.Lock()


def fitter_for(
    cache: dict[int, RewardFitter], levels: int, n_features: int, n_rows: int, eps: float
) -> RewardFitter:
    """A compiled reward problem for S = ``levels`` with room for ``n_rows`` (cached by S)."""
    f = cache.get(levels)
    if f is None or f.capacity < n_rows or f.eps != eps or f.n_features != n_features:
        f = cache[levels] = RewardFitter(n_features, levels, n_rows, eps=eps)
    return f


def fit_rewards(
    X: np.ndarray,
    ratings: np.ndarray,
    hyper: Hyperparameters,
    fitter: RewardFitter,
    progress: Progress | None = None,
) -> tuple[RewardModel, ...]:
    """The 4 reward models (PHASES order) for scaled X (N, 4, 12) and raw ratings (N, 4)."""
    out = []
    for j, phase in enumerate(PHASES):
        if progress:
            progress(j / 5, f"fitting the {phase.value} reward model")
        out.append(
            fitter.fit(
                X[:, j], ratings[:, j], l1_quadratic=hyper.l1_quadratic, l1_linear=hyper.l1_linear
            )
        )
    return tuple(out)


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
