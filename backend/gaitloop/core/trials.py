"""Closed-loop trial summaries: the paper's Table VII and the ✓/✗/? agreement counts (§VI).

A trial is a sequence of measurements: ``steps[0]`` is the initial measurement, ``steps[k]`` the
measurement after the k-th applied adaptation. Definitions (also in docs/method.md):

* **adaptations** of a trial: ``len(steps) − 1``.
* **APT** (adaptations per trial): for a trial in which the therapist judged the gait
  physiological, the index k of the first step with ``therapist_physiological`` (the square
  marker of Fig. 6). Trials that never reach it are *not* counted in APT (they have no value);
  they are reported separately as ``not_reached`` together with the mean number of adaptations
  they ran (``adaptations_not_reached``), so the censoring is visible. ``reached`` counts the
  trials that reached it and ``reached_share`` is that count as a share (in %) of ``trials``.
* **APT (algorithm)**: the same with the first ``algorithm_stop`` (the diamond marker);
  ``algorithm_not_reached`` counts trials in which the algorithm never said stop.
* **improved** / **not degraded**: share (in %) of adaptations k = 1..K after which the sum of
  the four ratings rose (``sum_k > sum_{k−1}``) / did not fall (``sum_k ≥ sum_{k−1}``), pooled
  over all adaptations of the trials in the group (per subject, and overall). An adaptation
  counts only when the measurements before and after it were both rated (``ratings_sum`` not
  None); ``adaptations`` in a summary is that number. An unrated step still counts for APT, the
  algorithm's stop and the answers: step indices are those of the trial, never renumbered.
* **agreement**: counts of responses ``agree`` (✓), ``disagree`` (✗), ``unsure`` (?) to the
  recommendations, and ``no_response`` for steps that had a recommendation but no answer.
  A step's ``response`` is the answer to the recommendation made at that measurement.

A summary row is JSON-ready: counts are ints, shares and means floats, and a value that does not
exist (APT of a group that never reached, a share of zero adaptations) is None, never NaN.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["RESPONSES", "RESPONSE_LABELS", "ROW_KEYS", "StepRecord", "TrialRecord", "summarise", "table7",
           "table7_by_strategy"]

RESPONSES: tuple[str, ...] = ("agree", "disagree", "unsure")
#: What the UI calls each answer (GET /meta).
RESPONSE_LABELS: dict[str, str] = {"agree": "Agree", "disagree": "Disagree", "unsure": "Unsure"}
assert tuple(RESPONSE_LABELS) == RESPONSES

ROW_KEYS: tuple[str, ...] = (
    "trials", "apt", "improved", "not_degraded", "adaptations", "reached", "reached_share",
    "not_reached", "adaptations_not_reached", "apt_algorithm", "algorithm_not_reached",
    *RESPONSES, "no_response",
)
"""The keys of a :func:`summarise` row, in the order the tables show them."""


@dataclass(frozen=True)
class StepRecord:
    """One measurement of a trial.

    Attributes:
        ratings_sum: sum of the four phase ratings at this measurement (4..12), or None when
            the measurement was not rated.
        response: the therapist's answer to the recommendation made here: "agree", "disagree",
            "unsure", or None (no recommendation or no answer).
        algorithm_stop: the algorithm said *stop* (physiological) at this measurement.
        therapist_physiological: the therapist judged the gait physiological here.
        setting, direction: the change applied after this measurement (None/0 for the last).
    """

    ratings_sum: float | None
    response: str | None = None
    algorithm_stop: bool = False
    therapist_physiological: bool = False
    setting: str | None = None
    direction: int = 0

    def __post_init__(self) -> None:
        if self.ratings_sum is not None and not np.isfinite(self.ratings_sum):
            raise ValueError(f"ratings_sum must be finite or None, got {self.ratings_sum!r}")
        if self.response is not None and self.response not in RESPONSES:
            raise ValueError(f"response must be one of {RESPONSES} or None, got {self.response!r}")


@dataclass(frozen=True)
class TrialRecord:
    """A closed-loop trial: ``steps[0]`` is the initial measurement (see module docstring)."""

    subject: str
    steps: tuple[StepRecord, ...]
    strategy: str = "paper"
    scenario: str | int | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(self.steps) == 0:
            raise ValueError("a trial needs at least its initial measurement")
        object.__setattr__(self, "steps", tuple(self.steps))

    @property
    def adaptations(self) -> int:
        return len(self.steps) - 1

    def first(self, flag: str) -> int | None:
        """Index of the first step with ``flag`` set (APT), or None if never."""
        for k, s in enumerate(self.steps):
            if getattr(s, flag):
                return k
        return None


def _pct(num: int, den: int) -> float | None:
    """``num`` as a share (in %) of ``den``; None when ``den`` is 0."""
    return 100.0 * num / den if den else None


def _mean(values: Sequence[int]) -> float | None:
    return float(np.mean(values)) if values else None


def summarise(records: Sequence[TrialRecord]) -> dict[str, Any]:
    """Table VII row and agreement counts for a group of trials (definitions above).

    Returns the keys :data:`ROW_KEYS`: ``trials``, ``adaptations``, ``reached``, ``not_reached``,
    ``algorithm_not_reached`` and the answer counts are ints; ``apt``, ``apt_algorithm`` and
    ``adaptations_not_reached`` are means in adaptations, ``improved``, ``not_degraded`` and
    ``reached_share`` shares in %; each of these is None when it does not exist.
    """
    apt = [t.first("therapist_physiological") for t in records]
    alg = [t.first("algorithm_stop") for t in records]
    reached = [a for a in apt if a is not None]
    not_reached = [t.adaptations for t, a in zip(records, apt, strict=True) if a is None]
    alg_reached = [a for a in alg if a is not None]
    up = same_or_up = n_adapt = 0
    counts = dict.fromkeys(RESPONSES + ("no_response",), 0)
    for t in records:
        sums = np.array([np.nan if s.ratings_sum is None else s.ratings_sum for s in t.steps],
                        dtype=float)
        d = np.diff(sums)
        d = d[np.isfinite(d)]  # both sides of the adaptation rated
        up += int((d > 0).sum())
        same_or_up += int((d >= 0).sum())
        n_adapt += d.size
        for s in t.steps:
            if s.response is not None:
                counts[s.response] += 1
            elif s.setting is not None:
                counts["no_response"] += 1
    return {
        "trials": len(records),
        "apt": _mean(reached),
        "improved": _pct(up, n_adapt),
        "not_degraded": _pct(same_or_up, n_adapt),
        "adaptations": n_adapt,
        "reached": len(reached),
        "reached_share": _pct(len(reached), len(records)),
        "not_reached": len(not_reached),
        "adaptations_not_reached": _mean(not_reached),
        "apt_algorithm": _mean(alg_reached),
        "algorithm_not_reached": len(alg) - len(alg_reached),
        **counts,
    }


def table7(records: Iterable[TrialRecord]) -> dict[str, Any]:
    """Table VII: ``{"subjects": {code: row}, "overall": row}`` with rows from :func:`summarise`.

    Subjects appear in order of first appearance; "overall" pools all trials (APT is the mean
    over all reached trials, improved/not degraded over all adaptations, as in the paper).
    """
    recs = list(records)
    if not recs:
        raise ValueError("table7 needs at least one trial record")
    by_subject: dict[str, list[TrialRecord]] = {}
    for t in recs:
        by_subject.setdefault(t.subject, []).append(t)
    return {
        "subjects": {s: summarise(ts) for s, ts in by_subject.items()},
        "overall": summarise(recs),
    }


def table7_by_strategy(records: Iterable[TrialRecord]) -> dict[str, dict[str, Any]]:
    """:func:`table7` for each strategy name found in the records."""
    groups: dict[str, list[TrialRecord]] = {}
    for t in records:
        groups.setdefault(t.strategy, []).append(t)
    return {name: table7(ts) for name, ts in groups.items()}
