"""A closed-loop trial with any plant, any rater and any strategy (paper §VI), as pure code.

* :class:`Plant` — the robot with its subject: settings (7,) physical in, a
  :class:`~gaitloop.core.signals.Recording` of a walk of given seconds out; optionally
  (:class:`HasGroundTruth`) a hidden quality index of the settings for simulator studies.
* :class:`Rater` — the therapist: rates the walk at the settings (4,) 1..3, reports the
  Table VI observations it sees, answers a recommendation ✓ / ✗ / ? and, at the strategy's stop,
  judges the final settings once more.
* :func:`run_loop` — one trial: per measurement the plant walks ``walk_s`` seconds, the features
  are extracted after the first ``transient_s`` seconds as from a real recording, the rater rates
  and observes, the strategy (a :class:`~gaitloop.core.control.Recommender`: ``forward``,
  ``paper`` or a baseline of :mod:`gaitloop.core.strategies`) proposes one step or stops, the
  rater answers and the step is applied. The trial ends at the strategy's stop or after ``cap``
  adaptations. The rater's physiological mark is all four phases rated 3; at a stop the rater
  watches the final settings once more before judging (the paper's therapists kept the subject
  walking while deciding).
* :func:`to_record` / :func:`to_records` — the :class:`~gaitloop.core.trials.TrialRecord` of a
  trial, whose :func:`~gaitloop.core.trials.table7` is the study tables' Table VII.

``gaitloop simulate trials`` (:func:`gaitloop.sim.trials.run_trial`) is this loop with the
virtual Lokomat and the virtual therapist.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from .features import extract_features
from .protocol import TRANSIENT_S, WALK_S
from .recommendation import Bounds, Recommender, StepContext, Visit
from .settings import as_array
from .signals import Recording
from .trials import StepRecord, TrialRecord

__all__ = ["HasGroundTruth", "Plant", "Rater", "TrialResult", "TrialStep", "is_physiological",
           "run_loop", "step_context", "to_record", "to_records"]


@runtime_checkable
class Plant(Protocol):
    """A gait robot with its subject attached."""

    def walk(self, settings: np.ndarray, seconds: float) -> Recording:
        """Apply ``settings`` (7,) physical, SETTINGS order, and walk ``seconds`` s from now:
        the recording (time from 0, the channels of :mod:`gaitloop.core.signals`, SI units)."""
        ...


@runtime_checkable
class HasGroundTruth(Protocol):
    """A plant that also knows how good a gait is (a simulator; a real robot does not)."""

    def ground_truth(self, settings: np.ndarray) -> float:
        """A hidden quality index of the gait at ``settings`` (7,) (lower is better)."""
        ...


@runtime_checkable
class Rater(Protocol):
    """A therapist watching one subject through a trial."""

    def rate(self, settings: np.ndarray) -> np.ndarray:
        """Watch the walk at ``settings`` (7,) and rate it: (4,) ints 1..3, PHASES order."""
        ...

    def observations(self) -> Mapping[str, float]:
        """What the rater sees in the walk just rated: Table VI observation → salience 0..1
        (empty when it reports none)."""
        ...

    def respond(self, setting: str, direction: int) -> str:
        """The answer to "change ``setting`` one step in ``direction`` (±1)": "agree",
        "disagree" or "unsure"."""
        ...

    def judge_final(self) -> bool:
        """At the strategy's stop: watch the same settings once more; True when physiological."""
        ...


@dataclass
class TrialStep:
    """One measured state of a trial and what followed it.

    Attributes:
        index: 0 for the initial measurement, k after the k-th adaptation.
        settings: (7,) physical settings walked.
        ratings: (4,) the rater's ratings 1..3.
        physiological: the rater judged the gait physiological here.
        ground_truth: the plant's hidden index at these settings, None without one.
        setting, direction, response: the step recommended here and the rater's answer (None /
            0 / None at the last measurement).
        stop: the strategy stopped here.
        confidence, unsure, reason: what the strategy said about its recommendation.
    """

    index: int
    settings: np.ndarray
    ratings: np.ndarray
    physiological: bool
    ground_truth: float | None
    setting: str | None = None
    direction: int = 0
    response: str | None = None
    stop: bool = False
    confidence: float | None = None
    unsure: bool | None = None
    reason: str | None = None


@dataclass
class TrialResult:
    """A trial: ``steps[0]`` is the initial measurement; ``recommender`` the strategy's name."""

    subject: str
    scenario: int | str | None
    recommender: str
    steps: list[TrialStep] = field(default_factory=list)

    @property
    def adaptations(self) -> int:
        return sum(1 for s in self.steps if s.setting is not None)

    @property
    def reached_at(self) -> int | None:
        """Adaptations applied before the rater first judged the gait physiological."""
        for s in self.steps:
            if s.physiological:
                return s.index
        return None


def is_physiological(ratings: np.ndarray) -> bool:
    """The paper's criterion: all four phases rated 3."""
    return bool(np.all(np.asarray(ratings) == 3))


def step_context(features: np.ndarray, settings: np.ndarray, step_index: int,
                 observations: Mapping[str, float] | None, locked: Iterable[str] = (),
                 bounds: Bounds | None = None, ratings: np.ndarray | None = None,
                 history: Sequence[Visit] = (),
                 body: tuple[float, float] | None = None) -> StepContext:
    """A :class:`~gaitloop.core.recommendation.StepContext`: raw features (4, 12), settings
    (7,) physical, ``observations`` Table VI observation → salience 0..1, ``ratings`` (4,) of
    the current walk, ``history`` the trial's earlier visits oldest first, ``body`` the
    subject's recorded (height m, mass kg) or None."""
    height, mass = (None, None) if body is None else body
    return StepContext(features=features, settings=settings, locked=frozenset(locked),
                       bounds=bounds, step_index=step_index, observations=observations,
                       ratings=None if ratings is None else np.asarray(ratings).copy(),
                       history=tuple(history), height_m=height, mass_kg=mass)


def run_loop(
    plant: Plant,
    rater: Rater,
    strategy: Recommender,
    settings: Mapping[str, float] | Sequence[float] | np.ndarray,
    *,
    cap: int = 20,
    subject: str = "",
    scenario: int | str | None = None,
    body: tuple[float, float] | None = None,
    locked: Iterable[str] = (),
    bounds: Bounds | None = None,
    walk_s: float = WALK_S,
    transient_s: float = TRANSIENT_S,
) -> TrialResult:
    """Run one closed-loop trial from ``settings`` (7,) physical (see the module docstring).

    Args:
        plant, rater, strategy: any objects with the :class:`Plant`, :class:`Rater` and
            :class:`~gaitloop.core.control.Recommender` methods.
        settings: the initial settings (7,) physical, or a mapping by key.
        cap: the most adaptations (the trial then ends with one more measurement).
        subject, scenario: labels of the trial's records.
        body: the subject's recorded (height m, mass kg), given to the strategy; None if unknown.
        locked, bounds: settings the strategy may not change; per-key safety bounds (physical).
        walk_s, transient_s: seconds walked per measurement, of which the first ``transient_s``
            are not used for the features.
    """
    u = as_array(settings)
    result = TrialResult(subject, scenario, strategy.name)
    visits: list[Visit] = []  # the trial's earlier measured states, given to the strategy
    for index in range(cap + 1):
        x = extract_features(plant.walk(u, walk_s), skip_s=transient_s).mean_legs()
        ratings = rater.rate(u)
        truth = float(plant.ground_truth(u)) if isinstance(plant, HasGroundTruth) else None
        step = TrialStep(index, u.copy(), ratings, is_physiological(ratings), truth)
        result.steps.append(step)
        if index == cap:
            break
        ctx = step_context(x, u.copy(), index, rater.observations(), locked, bounds,
                           ratings=ratings, history=visits, body=body)
        visits.append(Visit(u.copy(), np.asarray(ratings).copy(), np.asarray(x).copy()))
        rec = strategy.recommend(ctx)
        # read leniently: a strategy written elsewhere may return its own recommendation type
        step.confidence = getattr(rec, "confidence", None)
        step.unsure = getattr(rec, "unsure", None)
        step.reason = getattr(rec, "reason", None)
        if rec.stop or rec.setting is None:
            step.stop = True
            if not step.physiological:  # the rater keeps watching the final settings once more
                step.physiological = rater.judge_final()
            break
        step.setting, step.direction = rec.setting, int(rec.direction)
        step.response = rater.respond(step.setting, step.direction)
        proposed = getattr(rec, "proposed", None)
        if proposed is None:
            raise ValueError(f"{strategy.name}: recommendation without proposed settings")
        u = as_array(proposed)
    return result


def to_record(trial: TrialResult) -> TrialRecord:
    """The core :class:`~gaitloop.core.trials.TrialRecord` of a trial (every step rated; the
    algorithm's stop is the strategy's, the physiological mark the rater's)."""
    return TrialRecord(
        subject=trial.subject, strategy=trial.recommender, scenario=trial.scenario,
        steps=tuple(StepRecord(ratings_sum=float(np.sum(s.ratings)), response=s.response,
                               algorithm_stop=s.stop, therapist_physiological=s.physiological,
                               setting=s.setting, direction=s.direction)
                    for s in trial.steps))


def to_records(trials: Sequence[TrialResult]) -> list[TrialRecord]:
    """:func:`to_record` of each trial, in order."""
    return [to_record(t) for t in trials]
