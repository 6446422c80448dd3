"""Closed-loop trials on the simulator (paper §VI).

A trial starts a virtual subject at a Table VI scenario. At every step the plant walks the current
settings (15 s transient + 60 s), the features are extracted as from a real recording, the virtual
therapist rates the four phases and reports what it sees; the recommender proposes one step (or
stops); the therapist answers ✓/✗/? and applies the step. The trial ends at the recommender's stop
or after ``cap`` adaptations. The therapist's "physiological" mark is all four phases rated 3; when
the strategy stops, the therapist watches the final settings for one more bout before judging
(the paper's therapists kept the subject walking while deciding).

Per trial we record the ratings sums, responses, the first adaptation after which the therapist
judged the gait physiological (for APT), and the independent ground-truth index at start and end.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import pairwise

import numpy as np

from gaitloop.core.features import extract_features
from gaitloop.core.protocol import TRANSIENT_S, WALK_S
from gaitloop.core.settings import SETTING_KEYS, as_array
from gaitloop.core.trials import StepRecord, TrialRecord
from gaitloop.core.trials import summarise as core_summarise

from .ground_truth import ground_truth
from .physiology import ipg_settings
from .plant import VirtualLokomat
from .protocols import Scenario, scenario_settings
from .subjects import Subject, chart_body
from .therapist import VirtualTherapist, is_physiological
from .trial_therapist import TrialTherapist

# Ground-truth changes smaller than this count as "unchanged" (index units; the index is a
# deterministic function of the settings, so only steps that do not matter tie).
GT_TIE = 1e-6


__all__ = ["TrialResult", "TrialStep", "calibration", "make_context", "run_trial", "seeded_trial",
           "summarise", "to_record", "to_records"]


@dataclass
class TrialStep:
    """One measured state of a trial and what followed it."""

    index: int
    settings: np.ndarray
    ratings: np.ndarray
    physiological: bool
    ground_truth: float
    setting: str | None = None
    direction: int = 0
    response: str | None = None
    stop: bool = False
    confidence: float | None = None
    unsure: bool | None = None
    reason: str | None = None


@dataclass
class TrialResult:
    subject: str
    scenario: int
    recommender: str
    steps: list[TrialStep] = field(default_factory=list)

    @property
    def adaptations(self) -> int:
        return sum(1 for s in self.steps if s.setting is not None)

    @property
    def reached_at(self) -> int | None:
        """Adaptations applied before the therapist first judged the gait physiological."""
        for s in self.steps:
            if s.physiological:
                return s.index
        return None


def make_context(features, settings, step_index, observations, locked=(), bounds=None,
                 ratings=None, history=(), body=None):
    """A core ``StepContext``; ``observations`` maps Table VI observation → salience 0..1,
    ``ratings`` are the therapist's ratings of the current walk, ``history`` the trial's
    earlier visits (core ``Visit``: settings, ratings, features), oldest first, and ``body`` the
    subject's recorded (height m, mass kg) or None."""
    from gaitloop.core.control import StepContext

    height, mass = (None, None) if body is None else body
    return StepContext(features=features, settings=settings, locked=frozenset(locked),
                       bounds=bounds, step_index=step_index, observations=observations,
                       ratings=None if ratings is None else np.asarray(ratings).copy(),
                       history=tuple(history), height_m=height, mass_kg=mass)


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
    """Run one closed-loop trial (see module docstring)."""
    from gaitloop.core.control import Visit

    watcher = TrialTherapist(subject, therapist,
                             walk_rng or np.random.default_rng(np.random.SeedSequence([seed, 11])))
    u = scenario_settings(subject, scenario)
    plant = VirtualLokomat(subject, u, seed=seed)
    result = TrialResult(subject.code, scenario.number, recommender.name)
    visits: list = []  # the trial's earlier measured states (core Visit), given to the strategy
    for index in range(cap + 1):
        plant.set_settings(u)
        rec = plant.record(WALK_S)
        x = extract_features(rec, skip_s=TRANSIENT_S).mean_legs()
        ratings = watcher.rate(u)
        step = TrialStep(index, u.copy(), ratings, is_physiological(ratings), ground_truth(subject, u).index)
        result.steps.append(step)
        if index == cap:
            break
        ctx = make_context(x, u.copy(), index, watcher.observations(),
                           ratings=ratings, history=visits, body=chart_body(subject))
        visits.append(Visit(u.copy(), np.asarray(ratings).copy(), np.asarray(x).copy()))
        rec_ = recommender.recommend(ctx)
        step.confidence = getattr(rec_, "confidence", None)
        step.unsure = getattr(rec_, "unsure", None)
        step.reason = getattr(rec_, "reason", None)
        if rec_.stop or rec_.setting is None:
            step.stop = True
            if not step.physiological:  # the therapist keeps watching the final settings once more
                step.physiological = watcher.judge_final()
            break
        step.setting, step.direction = rec_.setting, int(rec_.direction)
        step.response = watcher.respond(step.setting, step.direction)
        proposed = getattr(rec_, "proposed", None)
        if proposed is None:
            raise ValueError(f"{recommender.name}: recommendation without proposed settings")
        u = as_array(proposed)
    return result


def to_record(trial: TrialResult) -> TrialRecord:
    """The core :class:`~gaitloop.core.trials.TrialRecord` of a simulated trial (every step rated;
    the algorithm's stop is the strategy's, the physiological mark the virtual therapist's)."""
    return TrialRecord(
        subject=trial.subject, strategy=trial.recommender, scenario=trial.scenario,
        steps=tuple(StepRecord(ratings_sum=float(np.sum(s.ratings)), response=s.response,
                               algorithm_stop=s.stop, therapist_physiological=s.physiological,
                               setting=s.setting, direction=s.direction)
                    for s in trial.steps))


def to_records(trials: Sequence[TrialResult]) -> list[TrialRecord]:
    """:func:`to_record` of each trial, in order."""
    return [to_record(t) for t in trials]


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
        gts = [s.ground_truth for s in t.steps]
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
            "start": float(np.mean([t.steps[0].ground_truth for t in trials])) if n else None,
            "end": float(np.mean([t.steps[-1].ground_truth for t in trials])) if n else None,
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
            rows.append((a.confidence, rb > ra, rb >= ra, b.ground_truth < a.ground_truth))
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
