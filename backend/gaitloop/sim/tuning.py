"""Tuning the forward strategy on closed-loop trials of the *training* subjects, never on the
test subjects and never on Table V (``gaitloop simulate tune``).

The product's training job cannot run closed-loop trials (they would be real patients), so what
ships is the ``ForwardConfig`` defaults; :func:`tune_on_folds` is how a default is chosen and
re-checked: every value of one field side by side on the development folds.

:func:`training_subjects` regenerates the virtual subjects of a simulated study from its seed
(``simulate_study`` draws them from the first child of ``SeedSequence(seed)``) and checks them
against the study's subjects table (height and mass), so that tuning runs on exactly the people
whose data trained the model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gaitloop.core.dataset import Dataset
from gaitloop.core.forward import ForwardConfig
from gaitloop.core.hyperparameters import Hyperparameters

from .dev_folds import fold_model, run_fold
from .steadiness import abab_share
from .subjects import Subject, sample_subjects
from .trials import TrialResult, summarise

__all__ = ["parse_grid", "training_subjects", "tune_on_folds"]


def training_subjects(seed: int, subjects_table: Sequence[Mapping[str, Any]]) -> list[Subject]:
    """The virtual subjects of ``simulate_study(len(subjects_table), seed)``; raises ValueError
    when they do not match the table (the data did not come from that simulated study)."""
    n = len(subjects_table)
    s_subj = np.random.SeedSequence(int(seed)).spawn(3)[0]
    subs = sample_subjects(n, np.random.default_rng(s_subj), prefix="S")
    for s, row in zip(subs, subjects_table, strict=True):
        if s.code != row["subject"] or abs(s.height_m - float(row["height_m"])) > 2e-3 \
                or abs(s.mass_kg - float(row["mass_kg"])) > 0.2:
            raise ValueError(f"subject {row['subject']} does not match simulate_study(seed={seed})")
    return subs


def parse_grid(spec: str) -> tuple[str, list[Any]]:
    """``"patience=none,3,4"`` → ("patience", [None, 3, 4]): one ``ForwardConfig`` field and its
    candidate values (``none`` → None, else int, else float)."""
    name, sep, values = spec.partition("=")
    if not sep or not name.strip() or not values.strip():
        raise ValueError(f"grid must look like FIELD=V1,V2,..., got {spec!r}")
    if name.strip() not in ForwardConfig.__dataclass_fields__:
        raise ValueError(f"ForwardConfig has no field {name.strip()!r}")

    def value(text: str) -> Any:
        text = text.strip()
        if text.lower() == "none":
            return None
        try:
            return int(text)
        except ValueError:
            return float(text)

    return name.strip(), [value(v) for v in values.split(",")]


def tune_on_folds(
    dataset: Dataset,
    subjects: Sequence[Subject],
    name: str,
    values: Sequence[Any],
    *,
    folds: int = 4,
    seed: int = 0,
    cap: int = 20,
) -> list[dict[str, Any]]:
    """One row per value of ``ForwardConfig.<name>`` on the development folds of the training
    ``subjects`` (:mod:`gaitloop.sim.dev_folds`: ``folds`` round-robin folds, each held out of a
    refitted model and walked through all ten scenarios; no ensemble, which decides nothing).

    Row keys: ``value``; ``trials``; ``reached`` (share of trials in %); ``apt``;
    ``adaptations`` (mean per trial); ``improved``, ``not_degraded`` (ratings sum, % of
    adaptations); ``not_degraded_gt`` (ground truth); ``abab`` (% of trials with an
    A → B → A move, :mod:`gaitloop.sim.steadiness`).
    """
    configs = {repr(v): {name: v} for v in values}
    trials: dict[str, list[TrialResult]] = {k: [] for k in configs}
    subjects = list(subjects)
    for f in range(min(folds, len(subjects))):
        fold = subjects[f::folds]
        model = fold_model(dataset, Hyperparameters(), [s.code for s in fold], seed=seed)
        for k, tr in run_fold(model, fold, configs, seed=seed, cap=cap).items():
            trials[k] += tr
    rows = []
    for v, (k, tr) in zip(values, trials.items(), strict=True):
        m = summarise(tr)
        rows.append({"value": v, "trials": len(tr),
                     "reached": 100.0 * sum(t.reached_at is not None for t in tr) / len(tr),
                     "apt": m["apt"], "adaptations": float(np.mean([t.adaptations for t in tr])),
                     "improved": m["improved"], "not_degraded": m["not_degraded"],
                     "not_degraded_gt": m["not_degraded_gt"], "abab": abab_share(tr)})
    return rows
