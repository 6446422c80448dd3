"""The closed-loop study of paper §VI on the simulator: the paper's method and every baseline on the
same unseen virtual subjects and scenarios (output format of ``gaitloop simulate trials``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gaitloop.core.forward import ForwardRecommender, train_forward
from gaitloop.core.model import Hyperparameters, train_model
from gaitloop.core.protocol import DEFAULT_STRATEGY
from gaitloop.core.strategies import MeanReversionRecommender, PaperRecommender, RandomRecommender
from gaitloop.core.trials import RESPONSES
from gaitloop.core.trials import table7 as core_table7

from .baselines import HeuristicRecommender, JumpOracleRecommender, OracleRecommender
from .pairing import trial_end, trial_records
from .protocols import SCENARIOS
from .steadiness import abab_share
from .subjects import sample_subjects
from .therapist import sample_raters
from .trials import TrialResult, calibration, oracle_target, seeded_trial, summarise, to_records

__all__ = ["run_study_trials", "table7", "unseen_draw"]

_BASELINE_KEYS = ("trials", "apt", "improved", "not_degraded", "improved_gt", "not_degraded_gt",
                  "reached", "reached_share", "ground_truth")


def table7(trials: Sequence[TrialResult], subjects) -> dict:
    """Table VII (:func:`gaitloop.core.trials.table7`, the study tables' own) per subject and
    overall, each subject labelled with its body."""
    t = core_table7(to_records(trials))
    label = {s.code: f"{s.code} ({s.height_m * 100:.0f}cm,{s.mass_kg:.0f}kg,{s.sex})"
             for s in subjects}
    return {"subjects": [{"subject": label[c], **row} for c, row in t["subjects"].items()],
            "overall": t["overall"]}


def unseen_draw(n_subjects: int, seed: int) -> tuple[list, list]:
    """The unseen test subjects T-01… and the two therapist profiles of a ``simulate trials
    --seed`` run (every strategy of the run, and anything that must pair with it, uses these)."""
    subjects = sample_subjects(n_subjects, np.random.default_rng(np.random.SeedSequence([seed, 4242])),
                               prefix="T")
    profiles = sample_raters(2, np.random.default_rng(np.random.SeedSequence([seed, 17])))
    return subjects, profiles


def run_study_trials(
    dataset,
    n_subjects: int,
    seed: int,
    scenarios: Sequence[int],
    *,
    cap: int = 20,
    progress: Callable[[int, int], None] | None = None,
    recommender: str = DEFAULT_STRATEGY,
    members: int = 8,
    model=None,
) -> dict:
    """Train the paper's model on ``dataset`` (core), then run all strategies.

    ``recommender`` is the strategy reported in ``table7``/``agreement``/``reached``; every other
    one is in ``baselines``. With ``recommender="forward"`` the forward strategy is trained
    exactly as the training job ships it (``core.forward.train_forward``, ``members`` bootstrap
    members, the ``ForwardConfig`` defaults), and ``paper`` joins the baselines. ``model`` skips
    training.
    """
    if recommender not in ("paper", "forward"):
        raise ValueError(f"unknown recommender {recommender!r} (paper, forward)")
    model = model or train_model(dataset, Hyperparameters())
    if recommender == "forward" and model.forward is None:
        model = train_forward(dataset, model, members=members, seed=seed)
    mean_settings = np.asarray(dataset.settings, dtype=float).mean(axis=0)
    subjects, profiles = unseen_draw(n_subjects, seed)
    factories = {
        "paper": lambda s, k: PaperRecommender(model),
        "heuristic": lambda s, k: HeuristicRecommender(),
        "mean_reversion": lambda s, k: MeanReversionRecommender(mean_settings),
        "random": lambda s, k: RandomRecommender(seed=k),
        "oracle": lambda s, k: OracleRecommender(oracle_target(s)),
        "oracle_jump": lambda s, k: JumpOracleRecommender(oracle_target(s)),
    }
    if recommender == "forward":
        factories = {"forward": lambda s, k: ForwardRecommender(model), **factories}
    results: dict[str, list[TrialResult]] = {k: [] for k in factories}
    chosen = [sc for sc in SCENARIOS if sc.number in set(scenarios)]
    for j, s in enumerate(subjects):
        for sc in chosen:
            for name, make in factories.items():
                results[name].append(seeded_trial(s, j, sc, make, profiles, seed, cap=cap))
        if progress is not None:
            progress(j + 1, n_subjects)
    main = summarise(results[recommender])
    out: dict[str, Any] = {
        "recommender": recommender,
        "table7": table7(results[recommender], subjects),
        "agreement": {k: main[k] for k in RESPONSES},
        "reached": main["reached"],
        "reached_share": main["reached_share"],
        "ground_truth": main["ground_truth"],
        "improved_gt": main["improved_gt"],
        "not_degraded_gt": main["not_degraded_gt"],
        "baselines": {},
    }
    for name in [n for n in factories if n != recommender]:
        m = summarise(results[name])
        out["baselines"][name] = {k: m[k] for k in _BASELINE_KEYS}
    out["settings_chosen"] = {
        name: _setting_counts(tr) for name, tr in results.items()
    }
    # one record per trial and strategy, so that two runs can be paired (sim.pairing)
    out["trials"] = {name: trial_records(tr) for name, tr in results.items()}
    # share (%) of trials with a move that undoes the one before it (sim.steadiness)
    out["abab_share"] = {name: abab_share(tr) for name, tr in results.items()}
    if recommender == "forward":
        thr = model.forward.config.unsure_below
        out["confidence"] = calibration(results["forward"], thr)
        out["agreement_by_strategy"] = {n: {k: m[k] for k in RESPONSES}
                                        for n, m in ((n, summarise(t)) for n, t in results.items())}
        out["stop_reasons"] = _stop_reasons(results["forward"])
        out["forward"] = {"config": model.forward.config.to_dict(),
                          "forward_r2": model.forward.forward.r2,
                          "members": len(model.forward.members)}
    return out


def _stop_reasons(trials: Sequence[TrialResult]) -> dict[str, int]:
    out: dict[str, int] = {}
    for t in trials:
        key = trial_end(t)
        out[key] = out.get(key, 0) + 1
    return out


def _setting_counts(trials: Sequence[TrialResult]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for t in trials:
        for s in t.steps:
            if s.setting:
                key = f"{s.setting}{'+' if s.direction > 0 else '-'}"
                counts[key] = counts.get(key, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))
