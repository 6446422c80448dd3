"""``gaitloop evaluate``: core's cross-validation in the command's JSON shape, plus the
mean-reversion baseline of Table V on the *same* splits.

Core (``gaitloop.core.crossval.cross_validate``) returns ``{"mean", "sd", "n"}`` leaves keyed
``"3"``/``"2"`` and ``"31"``...; the command writes ``[mean, sd]`` leaves keyed ``"S3"``/``"S2"``,
``"d31"``..., and ``"c1"``/``"c2"``/``"c3"``. NaN (an empty row/pair in every split, or the
undefined "no adaptation" C2) is written as ``null`` so that the output is strict JSON.

Mean reversion on Table V: for every split (same seed → same splits as core's, by
``core.evaluation.make_splits``), the target is the mean physiological settings of the training
rows' subjects; each validation condition gets one :class:`~gaitloop.core.strategies.
MeanReversionRecommender` step and is scored by core's ``table5_case``. This shows how much of
Table V's Case 1 a method gets by just moving towards the population mean.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from gaitloop.core.control import StepContext
from gaitloop.core.crossval import cross_validate
from gaitloop.core.evaluation import (
    aggregate,
    make_splits,
    table5_case,
    table5_percentages,
)
from gaitloop.core.strategies import MeanReversionRecommender

__all__ = ["command_shape", "evaluate_study", "mean_reversion_table5"]


def _pair(leaf: Mapping[str, Any]) -> list[float | None]:
    def clean(v: Any) -> float | None:
        v = float(v)
        return None if not math.isfinite(v) else v

    return [clean(leaf["mean"]), clean(leaf["sd"])]


def _map(d: Mapping[str, Any], key: Callable[[str], str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping) and "mean" in v and "sd" in v:
            out[key(k)] = _pair(v)
        else:
            out[key(k)] = _map(v, key)
    return out


def mean_reversion_table5(dataset, splits: int, seed: int, val_fraction: float = 0.2) -> dict[str, Any]:
    """Table V of the mean-reversion baseline on core's splits (same aggregate leaves as core)."""

    keys = dataset.condition_keys()
    phys = dataset.physiological_of_rows()
    per_split = []
    for train, val in make_splits(dataset, splits, seed, val_fraction):
        # one row per training condition: the subjects' physiological settings, averaged
        _, first_tr = np.unique(keys[train], return_index=True)
        target = phys[train][first_tr].mean(axis=0)
        rec = MeanReversionRecommender(target)
        _, first = np.unique(keys[val], return_index=True)
        rows = val[np.sort(first)]
        cases = []
        for i in rows:
            r = rec.recommend(StepContext(features=dataset.features[i], settings=dataset.settings[i]))
            cases.append(table5_case(r.setting, r.direction, phys[i] - dataset.settings[i]))
        per_split.append(table5_percentages(cases))
    return aggregate(per_split)


def command_shape(core_result: Mapping[str, Any], mean_reversion: Mapping[str, Any]) -> dict[str, Any]:
    """Core's cross-validation result + mean-reversion Table V → the command's JSON shape."""
    t3 = {f"S{s}": _map(v, lambda k: k if k in ("overall",) or not k.isdigit() else f"d{k}")
          for s, v in core_result["table3"].items()}
    t4 = _map(core_result["table4"], lambda k: k)
    case = lambda k: k.lower() if k in ("C1", "C2", "C3") else k
    t5: dict[str, Any] = {f"S{s}": _map(v, case) for s, v in core_result["table5"].items()}
    t5["mean_reversion"] = _map(mean_reversion, case)
    meta = {k: core_result[k] for k in ("splits", "seed", "levels", "n_rows", "n_conditions",
                                        "seconds", "hyper") if k in core_result}
    return {"table3": t3, "table4": t4, "table5": t5, "meta": meta}


def evaluate_study(dataset, *, splits: int, seed: int, progress=None, workers: int | None = None,
                   solver: str = "ipm", merge: bool = True) -> dict[str, Any]:
    """Run core's cross-validation and the mean-reversion baseline; the command's JSON shape.

    ``progress(fraction, message)``: the messages carry the time left (core's
    ``time_left_message``). ``solver``, ``merge``: the reward fit (core's ``cross_validate``)."""
    from concurrent.futures import ThreadPoolExecutor


    # the baseline runs on a thread of this process while the workers cross-validate (it needs
    # ≈ 25 ms of CPU per split: 12 s for 500 splits if it ran afterwards)
    with ThreadPoolExecutor(1) as pool:
        baseline = pool.submit(mean_reversion_table5, dataset, splits, seed)
        core = cross_validate(dataset, splits=splits, seed=seed, progress=progress,
                              workers=workers, solver=solver, merge=merge)
        return command_shape(core, baseline.result())
