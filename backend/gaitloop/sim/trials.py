"""Closed-loop trials on the simulator (paper §VI).

A trial starts a virtual subject at a Table VI scenario and runs the core's closed loop
(:func:`gaitloop.core.runner.run_loop`) with the virtual Lokomat as the plant and the virtual
therapist (:class:`~gaitloop.sim.trial_therapist.TrialTherapist`) as the rater: at every step the
plant walks the current settings (15 s transient + 60 s), the features are extracted as from a
real recording, the therapist rates the four phases and reports what it sees; the recommender
proposes one step (or stops); the therapist answers ✓/✗/? and the step is applied. The trial ends
at the recommender's stop or after ``cap`` adaptations.

Per trial we record the ratings sums, responses, the first adaptation after which the therapist
judged the gait physiological (for APT), and the independent ground-truth index at start and end.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise

import numpy as np

from gaitloop.core.runner import TrialResult, TrialStep, run_loop, to_record, to_records
from gaitloop.core.runner import step_context as make_context
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.core.trials import summarise as core_summarise

from .physiology import ipg_settings
from .plant import VirtualLokomat
from .protocols import Scenario, scenario_settings
from .subjects import Subject, chart_body
from .therapist import VirtualTherapist
from .trial_therapist import TrialTherapist

# Ground-truth changes smaller than this count as "unchanged" (index units; the index is a
# deterministic function of the settings, so only steps that do not matter tie).
GT_TIE = 1e-6


__all__ = ["TrialResult", "TrialStep", "calibration", "make_context", "run_trial", "seeded_trial",
           "summarise", "to_record", "to_records"]


def run_trial(
    subject: Subject,
    scenario: Scenario,
    recommender,
    therapist: VirtualTherapist,
    seed: int,
    *,
    cap: int = 20,
    walk_rng: np.random.Generator | None = None,
) -> TrialResult:
    """Run one closed-loop trial of ``subject`` from ``scenario`` (see module docstring): the
    virtual Lokomat seeded with ``seed``, ``therapist`` watching walks drawn from ``walk_rng``."""
    watcher = TrialTherapist(subject, therapist,
                             walk_rng or np.random.default_rng(np.random.SeedSequence([seed, 11])))
    u = scenario_settings(subject, scenario)
    plant = VirtualLokomat(subject, u, seed=seed)
    return run_loop(plant, watcher, recommender, u, cap=cap, subject=subject.code,
                    scenario=scenario.number, body=chart_body(subject))


def ground_truth_of(step: TrialStep) -> float:
    """The ground-truth index of a step of a simulated trial (the plant always has one)."""
    if step.ground_truth is None:
        raise ValueError("a step of a simulated trial has no ground-truth index")
    return step.ground_truth


def summarise(trials: Sequence[TrialResult]) -> dict[str, object]:
    """The Table VII row of :func:`gaitloop.core.trials.summarise` (the study tables' own) for
    these trials, plus the simulator's ground-truth columns.

    Keys: every key of :data:`gaitloop.core.trials.ROW_KEYS` (``reached`` a count of trials,
    ``reached_share``, ``improved`` and ``not_degraded`` shares in %, a value that does not
    exist None), then

    * ``improved_gt`` / ``not_degraded_gt``: share (in %) of the adaptations after which the
      ground-truth index fell / did not rise (ties within ``GT_TIE``): the same two shares on the
      simulator's hidden index instead of the ratings sum (not the paper's definition);
    * ``ground_truth``: ``{"start", "end"}``, the mean ground-truth index of the trials' first
      and last measurement.

    Every value is JSON-ready (None, never NaN).
    """
    row = core_summarise(to_records(trials))
    gt_improved = gt_not_degraded = n_adapt = 0
    for t in trials:
        gts = [ground_truth_of(s) for s in t.steps]
        for a, b in pairwise(gts):
            n_adapt += 1
            gt_improved += b < a - GT_TIE
            gt_not_degraded += b <= a + GT_TIE
    n = len(trials)
    return {
        **row,
        "improved_gt": 100.0 * gt_improved / n_adapt if n_adapt else None,
        "not_degraded_gt": 100.0 * gt_not_degraded / n_adapt if n_adapt else None,
        "ground_truth": {
            "start": float(np.mean([ground_truth_of(t.steps[0]) for t in trials])) if n else None,
            "end": float(np.mean([ground_truth_of(t.steps[-1]) for t in trials])) if n else None,
        },
    }


def calibration(trials: Sequence[TrialResult], threshold: float = 0.6) -> dict[str, object]:
    """Confidence calibration of the adaptations that carried a confidence: for "high"
    (confidence ≥ threshold) and "low" ones, the share after which the ratings sum rose
    (improved), did not fall (not degraded), and the ground-truth index fell; also per
    confidence quartile-like bins."""
    rows = []
    for t in trials:
        for a, b in zip(t.steps[:-1], t.steps[1:], strict=True):
            if a.setting is None or a.confidence is None:
                continue
            ra, rb = int(a.ratings.sum()), int(b.ratings.sum())
            rows.append((a.confidence, rb > ra, rb >= ra, ground_truth_of(b) < ground_truth_of(a)))
    if not rows:
        return {"n": 0}
    arr = np.array(rows, dtype=float)

    def part(mask: np.ndarray) -> dict[str, object]:
        n = int(mask.sum())
        if not n:
            return {"n": 0}
        return {"n": n, "improved": 100.0 * arr[mask, 1].mean(),
                "not_degraded": 100.0 * arr[mask, 2].mean(), "gt_improved": 100.0 * arr[mask, 3].mean()}

    c = arr[:, 0]
    bins = {}
    for lo, hi in ((0.0, 0.5), (0.5, 0.75), (0.75, 0.99), (0.99, 1.01)):
        bins[f"{lo:.2f}-{min(hi, 1.0):.2f}"] = part((c >= lo) & (c < hi))
    return {"n": len(rows), "threshold": threshold, "high": part(c >= threshold),
            "low": part(c < threshold), "bins": bins}


def oracle_target(subject: Subject) -> np.ndarray:
    """The hidden optimum the oracle knows: the subject's IPG (7,)."""
    return ipg_settings(subject)


assert len(SETTING_KEYS) == 7


def seeded_trial(subject: Subject, j: int, scenario: Scenario, make, profiles, seed: int, *,
                 cap: int = 20, therapist_tag: int = 1, walk_tag: int = 2,
                 seed_offset: int = 0) -> TrialResult:
    """One closed-loop trial of subject number ``j`` in ``scenario``, seeded from (seed, j,
    scenario) alone, so every strategy run through here sees the same therapist and walks.

    ``make(subject, k)`` builds the recommender (k = 1000 j + scenario number); the therapist
    profile alternates between the two ``profiles``; the tags keep a caller's streams (e.g.
    tuning) disjoint from the test run's.
    """
    k = 1000 * j + scenario.number
    therapist = VirtualTherapist(profiles[(j + scenario.number) % 2],
                                 np.random.default_rng(np.random.SeedSequence([seed, k, therapist_tag])))
    walk_rng = np.random.default_rng(np.random.SeedSequence([seed, k, walk_tag]))
    return run_trial(subject, scenario, make(subject, k), therapist, seed=k + seed_offset, cap=cap,
                     walk_rng=walk_rng)
