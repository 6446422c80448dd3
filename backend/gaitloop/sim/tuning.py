"""Tuning the forward strategy's stop and step choices on closed-loop trials of the *training*
subjects (issue 9), never on the test subjects and never on Table V.

* :func:`training_subjects` regenerates the virtual subjects of a simulated study from its seed
  (``simulate_study`` draws them from the first child of ``SeedSequence(seed)``) and checks them
  against the study's subjects table (height and mass), so that tuning runs on exactly the people
  whose data trained the model.
* :func:`tune_forward_held_out` (what ``simulate trials`` uses) does the same by inner
  cross-validation: folds of training subjects, each run with a model refitted without them, so
  that they are as unseen as test subjects; its grid is :data:`HISTORY_GRID`.
* :func:`tune_forward` runs every configuration of a small grid on the same training subjects,
  scenarios and therapists (seeds disjoint from ``run_study_trials``'s) and keeps the one with
  the best score: reached share first, then fewer adaptations, then not degraded. The full table
  of grid results is returned for the docs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from .protocols import SCENARIOS
from .subjects import Subject, sample_subjects
from .therapist import sample_raters
from .trials import TrialResult, seeded_trial, summarise

__all__ = ["DEFAULT_GRID", "HISTORY_GRID", "training_subjects", "tune_forward", "tune_forward_held_out"]

# The per-subject strategy (IPG estimate + ratings; docs/recommender.md): which visits to pool
# (last 2, last 1, the 2 best-rated), whether to revert a step after which the ratings sum fell
# by 2, and the strategy without the IPG estimate (ratings adaptation only) for comparison.
HISTORY_GRID: tuple[Mapping[str, Any], ...] = (
    {},
    {"ipg_pool": 1},
    {"ipg_best": 2},
    {"revert_drop": 2},
    {"target": False},
    # round 3: walk back to the best-rated visit when the ratings sum is 2 below it
    {"return_drop": 2},
)

# The population strategy of the first runs (cf594f4): stop thresholds × what to do when the
# ensemble is unsure (docs/recommender.md, history).
DEFAULT_GRID: tuple[Mapping[str, Any], ...] = (
    {"margin": 0.1, "min_gain": 0.05, "cap": 0.25},
    {"margin": 0.1, "min_gain": 0.3, "cap": 0.25},
    {"margin": -0.3, "min_gain": 0.05, "cap": 0.25},
    {"margin": 0.1, "min_gain": 0.05, "cap": 0.25, "unsure_fallback": "mean_reversion"},
    {"margin": 0.1, "min_gain": 0.3, "cap": 0.25, "unsure_fallback": "mean_reversion"},
    {"margin": -0.3, "min_gain": 0.05, "cap": 0.25, "unsure_fallback": "mean_reversion"},
)


def _needs_ensemble(cfg: Any) -> bool:
    """True when a configuration's choices depend on the ensemble's agreement."""
    return cfg.unsure_fallback != "none" or cfg.unsure_stop != "none"


def _tuning_trial(subject: Subject, j: int, scenario, rec, profiles, seed: int, cap: int) -> TrialResult:
    """A tuning trial: therapist and walk streams disjoint from the test run's."""
    return seeded_trial(subject, j, scenario, lambda *_: rec, profiles, seed, cap=cap,
                        therapist_tag=51, walk_tag=52, seed_offset=777_000)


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


def _score(m: Mapping[str, Any]) -> float:
    return (m["reached"] or 0.0) - 0.01 * (m["apt"] or 20.0) + 0.001 * (m["not_degraded"] or 0.0)


def tune_forward(
    model: Any,
    subjects: Sequence[Subject],
    *,
    seed: int = 0,
    scenarios: Sequence[int] = tuple(range(1, 11)),
    grid: Sequence[Mapping[str, Any]] = DEFAULT_GRID,
    cap: int = 20,
) -> tuple[Any, list[dict[str, Any]]]:
    """(model with the best configuration stored in its forward bundle, grid results)."""
    from gaitloop.core.forward import ForwardRecommender

    bundle = model.forward
    profiles = sample_raters(2, np.random.default_rng(np.random.SeedSequence([seed, 5150])))
    chosen = [sc for sc in SCENARIOS if sc.number in set(scenarios)]
    rows = []
    for g in grid:
        cfg = replace(bundle.config, **dict(g))
        rec = ForwardRecommender(model, cfg, ensemble=_needs_ensemble(cfg))
        trials = []
        for j, s in enumerate(subjects):
            for sc in chosen:
                trials.append(_tuning_trial(s, j, sc, rec, profiles, seed, cap))
        m = summarise(trials)
        rows.append({"config": cfg.to_dict(), "reached": m["reached"], "apt": m["apt"],
                     "improved": m["improved"], "not_degraded": m["not_degraded"],
                     "ground_truth": m["ground_truth"], "score": _score(m)})
    best = max(range(len(rows)), key=lambda i: rows[i]["score"])
    cfg = replace(bundle.config, **dict(grid[best]))
    meta = dict(bundle.meta, tuned={"subjects": [s.code for s in subjects], "seed": seed,
                                    "best": best, "grid": rows})
    return replace(model, forward=replace(bundle, config=cfg, meta=meta)), rows


def tune_forward_held_out(
    dataset: Any,
    model: Any,
    subjects: Sequence[Subject],
    *,
    seed: int = 0,
    grid: Sequence[Mapping[str, Any]] | None = None,
    cap: int = 20,
    fold_size: int = 4,
    members: int | None = None,
) -> tuple[Any, list[dict[str, Any]]]:
    """Tune on training ``subjects`` that the tuned model has *not* seen (inner cross-validation).

    ``subjects`` are split into folds of ``fold_size``; for each fold the paper model and the
    forward bundle are refitted on ``dataset`` without that fold (same hyperparameters;
    ``members`` ensemble members, by default only if a grid point needs the ensemble) and every
    grid point runs on the fold's trials; the trials of all folds are pooled per grid point, the
    best score wins and its configuration is stored in ``model``'s bundle. In-sample tuning would
    see reward and IPG models that already fit these subjects, so the per-subject adaptation
    (``core.forward_adapt``) and the IPG estimate would look better or worse than on new people.
    """
    from gaitloop.core.forward import ForwardRecommender, train_forward
    from gaitloop.core.model import train_model

    grid = DEFAULT_GRID if grid is None else grid
    base = model.forward.config
    if members is None:
        members = len(model.forward.members) if any(
            _needs_ensemble(replace(base, **dict(g))) for g in grid) else 0
    profiles = sample_raters(2, np.random.default_rng(np.random.SeedSequence([seed, 5150])))
    trials: list[list[Any]] = [[] for _ in grid]
    subjects = list(subjects)
    for f0 in range(0, len(subjects), fold_size):
        fold = subjects[f0:f0 + fold_size]
        rest = dataset.subset(~np.isin(np.asarray(dataset.subject), [s.code for s in fold]))
        inner = train_forward(rest, train_model(rest, model.hyper), members=members, seed=seed,
                              config=base, levels=model.forward.levels)
        for i, g in enumerate(grid):
            cfg = replace(base, **dict(g))
            rec = ForwardRecommender(inner, cfg, ensemble=_needs_ensemble(cfg))
            for j, s in enumerate(fold, start=f0):
                for sc in SCENARIOS:
                    trials[i].append(_tuning_trial(s, j, sc, rec, profiles, seed, cap))
    rows = []
    for g, tr in zip(grid, trials, strict=True):
        m = summarise(tr)
        rows.append({"config": replace(base, **dict(g)).to_dict(), "changes": dict(g),
                     "reached": m["reached"], "apt": m["apt"], "improved": m["improved"],
                     "not_degraded": m["not_degraded"], "ground_truth": m["ground_truth"],
                     "score": _score(m)})
    best = max(range(len(rows)), key=lambda i: rows[i]["score"])
    cfg = replace(base, **dict(grid[best]))
    meta = dict(model.forward.meta, tuned={"subjects": [s.code for s in subjects], "seed": seed,
                                           "best": best, "held_out": True, "fold_size": fold_size,
                                           "grid": rows})
    return replace(model, forward=replace(model.forward, config=cfg, meta=meta)), rows
