"""Study tables from the database: Table VII, ✓/✗/? agreement, inter-rater agreement.

The same functions feed the API (``/api/v1/study/...``), the CLI (``gaitloop study ...``), the
HTML report and — through :func:`records_from_rows` / :func:`agreement_from_rows` — the tests
that recompute the numbers from an export's CSV files. Definitions are those of
:mod:`gaitloop.core.trials` (Table VII) and :mod:`gaitloop.core.agreement`; how a logged trial
becomes a :class:`~gaitloop.core.trials.TrialRecord` is written in docs/research.md:

* only trials in state ``finished`` count (``include_running`` adds running ones; aborted
  trials never count);
* every step enters the record; an unrated one (e.g. a last measurement that nobody rated)
  has ``ratings_sum`` None. An adaptation counts for improved / not degraded only when the
  measurements before and after it are both rated; an unrated step still counts for APT, the
  algorithm's stop and the answers (step indices are never renumbered). A trial with no rated
  step is left out and counted in ``skipped``;
* a step's ``setting``/``direction`` is its applied change (several keys changed at once:
  the first in Table I order);
* people appear under pseudonymous codes ``P01, P02, …`` (:func:`person_codes`): users who
  rated, responded or operated, numbered by user id. Usernames never leave the service.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import Select, select
from sqlalchemy.orm import Session

from gaitloop.core import agreement as ag
from gaitloop.core.phases import PHASE_CODES
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.core.trials import RESPONSES, StepRecord, TrialRecord, table7, table7_by_strategy
from gaitloop.db.models import (
    Condition,
    Rating,
    StudySession,
    Subject,
    Trial,
    TrialStep,
    User,
)
from gaitloop.db.models.study import SESSION_KINDS
from gaitloop.errors import DomainError

__all__ = [
    "FilterError",
    "StudyFilter",
    "agreement_from_rows",
    "clean_json",
    "interrater",
    "parse_filter",
    "person_codes",
    "records_from_rows",
    "response_agreement",
    "study_table7",
    "trial_rows",
]



@dataclass(frozen=True)
class StudyFilter:
    """Which sessions count: started in [date_from, date_to], of one kind, of some subjects."""

    date_from: datetime | None = None
    date_to: datetime | None = None
    kind: str | None = None
    subjects: tuple[str, ...] = ()

    def apply(self, q: Select) -> Select:
        """Restrict a query that already joins StudySession and Subject."""
        if self.date_from is not None:
            q = q.where(StudySession.started_at >= self.date_from)
        if self.date_to is not None:
            q = q.where(StudySession.started_at <= self.date_to)
        if self.kind:
            q = q.where(StudySession.kind == self.kind)
        if self.subjects:
            q = q.where(Subject.code.in_(self.subjects))
        return q

    def to_dict(self) -> dict[str, Any]:
        return {
            "date_from": self.date_from.isoformat() if self.date_from else None,
            "date_to": self.date_to.isoformat() if self.date_to else None,
            "kind": self.kind,
            "subjects": list(self.subjects),
        }


class FilterError(DomainError):
    """A study filter that cannot be read (a date, the kind), naming the field."""


KINDS = SESSION_KINDS


def parse_filter(date_from: str | None = None, date_to: str | None = None,
                 kind: str | None = None, subject: Sequence[str] | None = None) -> StudyFilter:
    """A filter from text (API query, CLI options). Dates are ISO dates or date-times (UTC if
    no zone); a plain date as ``date_to`` includes that whole day.

    Raises:
        FilterError: with the offending field.
    """
    from datetime import UTC, timedelta

    def when(value: str | None, field: str) -> datetime | None:
        if not value:
            return None
        try:
            d = datetime.fromisoformat(value)
        except ValueError:
            raise FilterError("invalid", f"{field} must be an ISO date or date-time",
                              field) from None
        return d if d.tzinfo else d.replace(tzinfo=UTC)

    if kind is not None and kind not in KINDS:
        raise FilterError("invalid", "kind must be data_collection or closed_loop", "kind")
    to = when(date_to, "date_to")
    if to is not None and date_to and len(date_to) == 10:
        to = to + timedelta(days=1) - timedelta(microseconds=1)
    return StudyFilter(when(date_from, "date_from"), to, kind or None, tuple(subject or ()))


def clean_json(v: Any) -> Any:
    """nan/inf → None, numpy scalars → Python, recursively (JSON has no NaN)."""
    if isinstance(v, dict):
        return {str(k): clean_json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [clean_json(x) for x in v]
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def person_codes(session: Session) -> dict[int, str]:
    """user id → ``P01…``: every user who rated, responded to a recommendation or operated a
    session, by the code stored with the account (``User.person_code``: assigned once at
    creation, so codes stay the same when someone new takes part, and across export → import →
    export)."""
    ids: set[int] = set(session.scalars(select(Rating.rater_id).distinct()))
    ids |= {i for i in session.scalars(select(TrialStep.response_user_id).distinct()) if i}
    ids |= {i for i in session.scalars(select(StudySession.operator_id).distinct()) if i}
    if not ids:
        return {}
    return {u.id: u.person_code for u in session.scalars(select(User).where(User.id.in_(ids)))}


# --- Table VII and ✓/✗/? from logged trials ---------------------------------------------------


def _first_change(change: Mapping[str, Any] | None) -> tuple[str | None, int]:
    if not change:
        return None, 0
    changes = change.get("changes") or {}
    for k in SETTING_KEYS:
        if k in changes:
            d = float(changes[k]["to"]) - float(changes[k]["from"])
            return k, int(np.sign(d))
    return None, 0


def trial_rows(
    session: Session, flt: StudyFilter | None = None, include_running: bool = False
) -> list[dict[str, Any]]:
    """One dict per trial with its steps (plain values, people as codes), oldest first."""
    flt = flt or StudyFilter()
    states = ("finished", "running") if include_running else ("finished",)
    q = (select(Trial, StudySession, Subject)
         .join(StudySession, StudySession.id == Trial.session_id)
         .join(Subject, Subject.id == StudySession.subject_id)
         .where(Trial.state.in_(states)).order_by(Trial.id))
    q = flt.apply(q)
    rows = session.execute(q).all()
    if not rows:
        return []
    codes = person_codes(session)
    steps_by: dict[int, list[TrialStep]] = defaultdict(list)
    for s in session.scalars(select(TrialStep).where(
            TrialStep.trial_id.in_([t.id for t, *_ in rows])).order_by(TrialStep.index)):
        steps_by[s.trial_id].append(s)
    out = []
    for trial, _visit, subject in rows:
        steps = []
        for s in steps_by[trial.id]:
            setting, direction = _first_change(s.applied_change)
            rec = s.recommendation or {}
            steps.append({
                "index": s.index, "ratings_sum": s.ratings_sum, "response": s.response,
                "algorithm_stop": bool(s.algorithm_stop),
                "therapist_physiological": bool(s.therapist_physiological),
                "applied_setting": setting, "applied_direction": direction,
                "rec_setting": None if rec.get("stop") else rec.get("setting"),
                "rec_stop": bool(rec.get("stop")) if rec else None,
                "responder": codes.get(s.response_user_id) if s.response_user_id else None,
            })
        out.append({"trial": trial.id, "subject": subject.code, "strategy": trial.strategy,
                    "scenario": trial.scenario, "state": trial.state,
                    "body": {"height_cm": subject.height_cm, "weight_kg": subject.weight_kg,
                             "sex": subject.sex},
                    "steps": steps})
    return out


def records_from_rows(rows: Iterable[Mapping[str, Any]]) -> tuple[list[TrialRecord], int]:
    """TrialRecords with every step (an unrated one has ``ratings_sum`` None) and the number of
    trials skipped because none of their steps was rated.

    ``rows``: :func:`trial_rows` output, or the same shape rebuilt from an export's CSVs.
    Unrated steps are kept so that step indices — APT, the algorithm's stop, the answers — stay
    those of the trial; :func:`gaitloop.core.trials.summarise` leaves the adaptations next to
    them out of improved / not degraded.
    """
    records, skipped = [], 0
    for t in rows:
        steps = [
            StepRecord(ratings_sum=None if s["ratings_sum"] in (None, "")
                       else float(s["ratings_sum"]),
                       response=s["response"] or None,
                       algorithm_stop=bool(s["algorithm_stop"]),
                       therapist_physiological=bool(s["therapist_physiological"]),
                       setting=s["applied_setting"] or None,
                       direction=int(s["applied_direction"] or 0))
            for s in sorted(t["steps"], key=lambda s: int(s["index"]))
        ]
        if all(s.ratings_sum is None for s in steps):
            skipped += 1
            continue
        records.append(TrialRecord(subject=t["subject"], steps=tuple(steps),
                                   strategy=t["strategy"], scenario=t.get("scenario"),
                                   meta={"trial": t["trial"]}))
    return records, skipped


def study_table7(session: Session, flt: StudyFilter | None = None,
                 include_running: bool = False) -> dict[str, Any]:
    """Table VII per subject and overall, for all trials and per strategy (JSON-ready)."""
    rows = trial_rows(session, flt, include_running)
    records, skipped = records_from_rows(rows)
    bodies = {r["subject"]: r["body"] for r in rows}
    out: dict[str, Any] = {"n_trials": len(records), "skipped": skipped,
                           "filter": (flt or StudyFilter()).to_dict(), "bodies": bodies}
    if records:
        out["all"] = table7(records)
        out["strategies"] = table7_by_strategy(records)
    else:
        out["all"] = None
        out["strategies"] = {}
    return clean_json(out)


def _counts() -> dict[str, int]:
    return dict.fromkeys((*RESPONSES, "no_response"), 0)


def agreement_from_rows(rows: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """✓/✗/? per responder and per recommended setting, overall and per strategy.

    Counted over steps that carry a recommendation of a setting change (stops are counted
    separately under setting ``stop``); a step without an answer counts as ``no_response``.
    """
    def empty() -> dict[str, Any]:
        return {"overall": _counts(), "by_therapist": defaultdict(_counts),
                "by_setting": defaultdict(_counts)}

    groups: dict[str, dict[str, Any]] = defaultdict(empty)
    for t in rows:
        for s in t["steps"]:
            if s.get("rec_stop") in (None, ""):
                continue  # no recommendation at this step
            stop = s["rec_stop"] in (True, "true", "True", 1, "1")
            setting = "stop" if stop else (s.get("rec_setting") or "unknown")
            answer = s.get("response") or "no_response"
            who = s.get("responder") or "none"
            for g in (groups["all"], groups[t["strategy"]]):
                g["overall"][answer] += 1
                g["by_setting"][setting][answer] += 1
                if answer != "no_response":
                    g["by_therapist"][who][answer] += 1

    def finish(g: dict[str, Any]) -> dict[str, Any]:
        order = {k: i for i, k in enumerate((*SETTING_KEYS, "stop", "unknown"))}
        return {"overall": g["overall"],
                "by_therapist": {k: g["by_therapist"][k] for k in sorted(g["by_therapist"])},
                "by_setting": {k: g["by_setting"][k]
                               for k in sorted(g["by_setting"], key=lambda k: order.get(k, 99))}}

    all_group = finish(groups["all"]) if "all" in groups else finish(empty())
    return {"all": all_group,
            "strategies": {k: finish(v) for k, v in sorted(groups.items()) if k != "all"}}


def response_agreement(session: Session, flt: StudyFilter | None = None,
                       include_running: bool = False) -> dict[str, Any]:
    rows = trial_rows(session, flt, include_running)
    return {"n_trials": len(rows), "filter": (flt or StudyFilter()).to_dict(),
            **agreement_from_rows(rows)}


# --- inter-rater agreement on conditions rated by several raters --------------------------------


def rating_matrices(
    ratings: Iterable[tuple[Any, str, str, int]],
) -> tuple[list[str], list[Any], dict[str, np.ndarray]]:
    """(condition, rater, phase, value) tuples → rater names, units (conditions rated by ≥ 2
    raters), and per phase a raters × units matrix (nan = not rated)."""
    by_cond: dict[Any, dict[str, dict[str, int]]] = defaultdict(lambda: defaultdict(dict))
    for cond, rater, phase, value in ratings:
        by_cond[cond][rater][phase] = int(value)
    units = sorted((c for c, rs in by_cond.items() if len(rs) >= 2), key=lambda c: (str(type(c)), c))
    names = sorted({r for c in units for r in by_cond[c]})
    mats = {}
    for phase in PHASE_CODES:
        m = np.full((len(names), len(units)), np.nan)
        for j, c in enumerate(units):
            for i, r in enumerate(names):
                v = by_cond[c].get(r, {}).get(phase)
                if v is not None:
                    m[i, j] = v
        mats[phase] = m
    return names, units, mats


def interrater_from_ratings(
    ratings: Iterable[tuple[Any, str, str, int]], *, n_boot: int = 1000, seed: int = 0,
    weights: str = "linear",
) -> dict[str, Any]:
    """Per phase (and pooled over phases): exact agreement, weighted kappa per pair, ordinal α,
    each with a percentile bootstrap CI over conditions."""
    names, units, mats = rating_matrices(ratings)
    out: dict[str, Any] = {"raters": names, "n_conditions": len(units), "phases": {}}
    if len(names) < 2 or not units:
        out["pooled"] = None
        return clean_json(out)
    for k, phase in enumerate(PHASE_CODES):
        out["phases"][phase] = ag.summary(mats[phase], names, n_boot=n_boot, seed=seed + 100 * k,
                                          weights=weights)
    # pooled: every (condition, phase) is a unit
    pooled = np.hstack([mats[p] for p in PHASE_CODES])
    out["pooled"] = ag.summary(pooled, names, n_boot=n_boot, seed=seed + 1000, weights=weights)
    return clean_json(out)


def db_ratings(session: Session, flt: StudyFilter | None = None) -> list[tuple[int, str, str, int]]:
    """(condition id, rater code, phase, value) for the filtered sessions."""
    flt = flt or StudyFilter()
    codes = person_codes(session)
    q = (select(Rating.condition_id, Rating.rater_id, Rating.phase, Rating.value)
         .join(Condition, Condition.id == Rating.condition_id)
         .join(StudySession, StudySession.id == Condition.session_id)
         .join(Subject, Subject.id == StudySession.subject_id))
    q = flt.apply(q)
    return [(c, codes[r], p, v) for c, r, p, v in session.execute(q)]


def interrater(session: Session, flt: StudyFilter | None = None, *, n_boot: int = 1000,
               seed: int = 0, weights: str = "linear") -> dict[str, Any]:
    out = interrater_from_ratings(db_ratings(session, flt), n_boot=n_boot, seed=seed,
                                  weights=weights)
    out["filter"] = (flt or StudyFilter()).to_dict()
    return out


def usernames_for(session: Session, codes: Sequence[str]) -> dict[str, str]:
    """code → username (for researchers inside the service; never exported)."""
    inv = {c: uid for uid, c in person_codes(session).items()}
    ids = [inv[c] for c in codes if c in inv]
    names = dict(session.execute(select(User.id, User.username).where(User.id.in_(ids))).all())
    return {c: names.get(inv[c], "") if c in inv else "" for c in codes}
