"""Development folds of the forward strategy on *training* subjects.

The test subjects (``simulate trials``' T-01…T-10) are for the final run only; development runs
here, on the training study's own virtual subjects: a fold of them is held out, the paper model
and the forward bundle are refitted on the rest of the study, and the fold's subjects walk all
ten scenarios with therapist and walk streams disjoint from both the test run and the tuning
(:mod:`gaitloop.sim.tuning`). :func:`diagnose` says per trial which settings were still off the
subject's IPG (in grid steps) at the end — the diagnosis of trials that end at the cap.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from gaitloop.core.dataset import Dataset
from gaitloop.core.forward import ForwardConfig, ForwardRecommender, train_forward
from gaitloop.core.model import Hyperparameters, TrainedModel, train_model
from gaitloop.core.settings import SETTING_KEYS, SETTINGS

from .physiology import ipg_settings
from .protocols import SCENARIOS
from .subjects import Subject
from .therapist import sample_raters
from .trials import TrialResult, seeded_trial

__all__ = ["diagnose", "fold_model", "run_fold"]

_STEP = np.array([s.step for s in SETTINGS])


def _constant(rec: Any) -> Callable[[Subject, int], Any]:
    """A recommender factory that hands out ``rec`` for every subject and trial."""
    return lambda s, k: rec


def fold_model(dataset: Dataset, hyper: Hyperparameters, held_out: Sequence[str], *,
               members: int = 0, seed: int = 0, config: ForwardConfig | None = None) -> TrainedModel:
    """Paper model + forward bundle refitted on ``dataset`` without the ``held_out`` subjects."""
    rest = dataset.subset(~np.isin(np.asarray(dataset.subject), list(held_out)))
    return train_forward(rest, train_model(rest, hyper), members=members, seed=seed, config=config)


def run_fold(
    model: TrainedModel,
    subjects: Sequence[Subject],
    configs: Mapping[str, Mapping[str, Any]],
    *,
    seed: int = 0,
    cap: int = 20,
    scenarios: Sequence[int] = tuple(range(1, 11)),
    ensemble: bool = False,
    extra: Mapping[str, Callable[[Subject, int], Any]] | None = None,
) -> dict[str, list[TrialResult]]:
    """Trials of every named forward configuration (changes to the bundle's config) and of the
    ``extra`` strategy factories on ``subjects`` × ``scenarios``; the subject's index j is its
    position in the study (from its code), so a subject always gets the same streams."""
    assert model.forward is not None, "fold_model's models carry a forward bundle"
    profiles = sample_raters(2, np.random.default_rng(np.random.SeedSequence([seed, 6160])))
    makers: dict[str, Callable[[Subject, int], Any]] = {}
    for name, changes in configs.items():
        cfg = replace(model.forward.config, **dict(changes))
        makers[name] = _constant(ForwardRecommender(model, cfg, ensemble=ensemble))
    makers.update(extra or {})
    chosen = [sc for sc in SCENARIOS if sc.number in set(scenarios)]
    out: dict[str, list[TrialResult]] = {n: [] for n in makers}
    for s in subjects:
        j = int(s.code.split("-")[-1])
        for sc in chosen:
            for name, make in makers.items():
                out[name].append(seeded_trial(s, j, sc, make, profiles, seed, cap=cap,
                                              therapist_tag=61, walk_tag=62, seed_offset=888_000))
    return out


def diagnose(trial: TrialResult, subject: Subject) -> dict[str, Any]:
    """Where a trial ended: reached or not, adaptations, and the signed distance of the final
    settings from the subject's IPG in grid steps per setting (only settings ≥ 1 step off)."""
    gap = (trial.steps[-1].settings - ipg_settings(subject)) / _STEP
    return {"subject": subject.code, "scenario": trial.scenario, "reached": trial.reached_at is not None,
            "adaptations": trial.adaptations, "end": trial.steps[-1].reason or "cap",
            "off": {k: round(float(g), 1) for k, g in zip(SETTING_KEYS, gap, strict=True)
                    if abs(g) >= 0.99}}
