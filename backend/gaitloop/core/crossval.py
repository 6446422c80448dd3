"""Repeated random 80/20 cross-validation of the method (paper §V), in worker processes.

Every split fits a scaler and a steady-state model once and the four reward models per rating
scale S in ``levels``, on merged weighted rows (:func:`gaitloop.core.fitting.merge_rows`) with
the dedicated interior-point method; reward fitters (and Clarabel's compiled fallback problem,
one per S, sized for the largest training set, smaller ones padded) are cached per worker
process. ``solver="clarabel", merge=False`` is the previous path (the reference). Workers are
started with the ``spawn`` method: forking a process after the solver's threads have started
can hang the child.

Progress messages carry the time left, extrapolated from the splits done so far, and once the
run is under way the whole run's estimate (:func:`time_left_message`).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import replace
from typing import Any

import numpy as np

from .dataset import Dataset
from .evaluation import aggregate, make_splits, split_tables
from .model import Hyperparameters, Progress, fit_rewards, fit_steady, fitter_for
from .reward import RewardFitter
from .scaling import Scaler

__all__ = ["cross_validate", "default_workers", "evaluate_splits", "time_left_message"]

_STATE: dict[str, Any] = {}
_THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS")


def default_workers() -> int:
    """Worker processes used when ``workers=None``: the usable CPU count (at most 8)."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        n = os.cpu_count() or 1
    return max(1, min(8, n))


def time_left_message(
    done: int, total: int, elapsed: float, workers: int, rate: float | None = None
) -> str:
    """``"d/K splits, about T s left"`` after ``elapsed`` seconds for ``done`` splits.

    ``rate``: seconds per split measured once the run is under way (without the workers'
    start-up); with it the message adds the whole run's estimate, elapsed + time left
    (``" (K splits: about E s with W workers)"``). Without it T = elapsed / done per split."""
    if done <= 0:
        return f"0/{total} splits, timing the first ones"
    left = (elapsed / done if rate is None else rate) * (total - done)
    text = f"{done}/{total} splits, about {_seconds(left)} left"
    if rate is None:
        return text
    return text + f" ({total} splits: about {_seconds(elapsed + left)} with {workers} worker" \
        f"{'s' if workers != 1 else ''})"


def _seconds(t: float) -> str:
    return f"{t:.0f} s" if t < 120 else f"{t / 60:.1f} min"


def _init(
    dataset: Dataset, hyper: Hyperparameters, levels: Sequence[int], capacity: int,
    solver: str = "ipm", merge: bool = True,
) -> None:
    _STATE.update(dataset=dataset, hyper=hyper, levels=tuple(levels), fitters={}, capacity=capacity,
                  solver=solver, merge=merge)


def evaluate_splits(
    dataset: Dataset,
    splits: Sequence[tuple[np.ndarray, np.ndarray]],
    hyper: Hyperparameters,
    levels: Sequence[int] = (3, 2),
    fitters: dict[int, RewardFitter] | None = None,
    capacity: int | None = None,
    *,
    solver: str = "ipm",
    merge: bool = True,
) -> list[dict[str, Any]]:
    """Tables III–V for each (train, validation) split, in this process.

    ``fitters`` caches reward fitters by S; pass the same dict across calls to reuse them (each
    is sized for the largest training set of ``splits``; smaller ones are padded). ``solver``
    and ``merge``: see :class:`gaitloop.core.reward.RewardFitter` and
    :func:`gaitloop.core.fitting.fit_rewards`.
    """
    cache = {} if fitters is None else fitters
    capacity = capacity or max(len(tr) for tr, _ in splits)
    out = []
    for train, val in splits:
        part = dataset.subset(train)
        scaler = Scaler.fit(part.features)
        X = scaler.transform(part.features)
        steady = fit_steady(part, X, hyper)
        rewards_by_level = {}
        for S in levels:
            h = replace(hyper, levels=S)
            fitter = fitter_for(cache, S, X.shape[2], capacity, h.eps, solver)
            rewards_by_level[S] = fit_rewards(X, part.ratings, h, fitter, merge=merge)
        out.append(
            split_tables(dataset, val, scaler, rewards_by_level, steady, hyper.alpha, hyper.beta)
        )
    return out


def _run_chunk(chunk: list[tuple[np.ndarray, np.ndarray]]) -> list[dict[str, Any]]:
    return evaluate_splits(
        _STATE["dataset"], chunk, _STATE["hyper"], _STATE["levels"], _STATE["fitters"],
        _STATE["capacity"], solver=_STATE["solver"], merge=_STATE["merge"],
    )


def cross_validate(
    dataset: Dataset,
    *,
    splits: int = 500,
    seed: int = 0,
    levels: Sequence[int] = (3, 2),
    workers: int | None = None,
    progress: Progress | None = None,
    hyper: Hyperparameters | None = None,
    val_fraction: float = 0.2,
    chunk_size: int = 2,
    solver: str = "ipm",
    merge: bool = True,
) -> dict[str, Any]:
    """Tables III, IV and V as mean/sd over ``splits`` random condition-wise splits.

    Args:
        dataset: the study.
        splits: K (paper: 500).
        seed: seed of the splits (results are reproducible for a given seed and data).
        levels: rating scales to evaluate (3 and/or 2).
        workers: processes (``None``: :func:`default_workers`; ≤ 1: run in this process).
        progress: ``progress(fraction, message)`` after every finished chunk of splits.
        hyper: λ1, λ2, λ3, α, β, ε (``levels`` in it is ignored; defaults if None).
        solver, merge: the reward fit (default: interior-point method on merged rows;
            ``"clarabel"``, False: the reference path).

    Returns:
        ``{"table3": {"3"|"2": {phase|"overall": {"31"|"32"|"21": {"mean","sd","n"}}}},
        "table4": {key|"overall": {...}}, "table5": {"3"|"2": {row|"overall": {"C1"|"C2"|"C3":
        {...}}}}, "splits", "seed", "levels", "n_rows", "n_conditions", "workers", "seconds",
        "hyper"}`` — percentages in %, errors in fractions of the range.
    """
    hyper = hyper or Hyperparameters()
    levels = tuple(int(s) for s in levels)
    if not levels or any(s not in (2, 3) for s in levels):
        raise ValueError(f"levels must be a non-empty subset of (3, 2), got {levels}")
    t0 = time.perf_counter()
    all_splits = make_splits(dataset, splits, seed, val_fraction)
    capacity = max(len(tr) for tr, _ in all_splits)
    chunks = [all_splits[i : i + chunk_size] for i in range(0, len(all_splits), chunk_size)]
    n_workers = default_workers() if workers is None else max(1, int(workers))
    results: list[list[dict[str, Any]] | None] = [None] * len(chunks)
    done = 0

    t_start = time.perf_counter()
    first: list[tuple[float, int]] = []  # (time, splits done) at the first finished chunk
    steady_after = 2 * n_workers * chunk_size  # splits after the first chunk before a rate counts

    def report() -> None:
        if not progress:
            return
        now = time.perf_counter()
        rate = None
        if done and not first:
            first.append((now, done))
        elif first and done - first[0][1] >= min(steady_after, len(all_splits) - first[0][1]):
            rate = (now - first[0][0]) / (done - first[0][1])
        msg = time_left_message(done, len(all_splits), now - t_start, n_workers, rate)
        progress(done / len(all_splits), msg)

    report()

    if n_workers <= 1:
        fitters: dict[int, RewardFitter] = {}
        for i, chunk in enumerate(chunks):
            results[i] = evaluate_splits(dataset, chunk, hyper, levels, fitters, capacity,
                                         solver=solver, merge=merge)
            done += len(chunk)
            report()
    else:
        saved = {k: os.environ.get(k) for k in _THREAD_ENV}
        os.environ.update(dict.fromkeys(_THREAD_ENV, "1"))  # inherited by the spawned workers
        try:
            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(
                n_workers, mp_context=ctx, initializer=_init,
                initargs=(dataset, hyper, levels, capacity, solver, merge)
            ) as pool:
                pending = {pool.submit(_run_chunk, c): i for i, c in enumerate(chunks)}
                for k, v in saved.items():  # workers have started; restore the parent's env
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
                while pending:
                    finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        i = pending.pop(fut)
                        results[i] = fut.result()
                        done += len(chunks[i])
                    report()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    per_split = [r for chunk in results for r in (chunk or [])]
    agg = aggregate(per_split)
    return {
        "table3": agg["table3"],
        "table4": agg["table4"],
        "table5": agg["table5"],
        "splits": len(per_split),
        "seed": seed,
        "levels": list(levels),
        "n_rows": len(dataset),
        "n_conditions": int(np.unique(dataset.condition_keys()).size),
        "workers": n_workers,
        "solver": solver,
        "merge": merge,
        "seconds": round(time.perf_counter() - t0, 3),
        "hyper": hyper.to_dict(),
    }
