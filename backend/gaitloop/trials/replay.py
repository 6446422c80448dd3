"""Replay: run another model version over the logged measurements of past trials.

For every logged step that has a measurement (a recording with features) and a logged
recommendation, the chosen model version recommends from the same features, settings (the step's
condition), locks and safety bounds. The result says what it would have recommended, how often it
agrees with what was recommended then (same setting and direction, or both *stop*), and how its
agreement splits by the therapists' ✓/✗/? answers to the logged recommendation — so a new model
can be judged against the therapists' judgement before it is activated.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.core.control import StepContext
from gaitloop.core.settings import SETTING_KEYS, as_array
from gaitloop.db.models import (
    Condition,
    ModelVersion,
    Recording,
    StudySession,
    Subject,
    Trial,
    TrialStep,
)
from gaitloop.errors import DomainError
from gaitloop.exports.study_tables import StudyFilter, clean_json
from gaitloop.formats.feature_json import mean_matrix
from gaitloop.trials.recommenders import _bounds, recommendation_dict, recommender_for

__all__ = ["ReplayError", "replay", "same_recommendation"]


class ReplayError(DomainError):
    """A replay that cannot run (the model version is unknown, not ready or unreadable)."""


def _key(rec: dict[str, Any] | None) -> tuple[str, int] | None:
    if not rec:
        return None
    if rec.get("stop") or not rec.get("setting"):
        return ("stop", 0)
    return (str(rec["setting"]), int(rec.get("direction") or 0))


def same_recommendation(a: dict[str, Any] | None, b: dict[str, Any] | None) -> bool:
    """Same setting and direction, or both stop."""
    return _key(a) is not None and _key(a) == _key(b)


def replay(
    session: Session, model_id: int, strategy: str | None = None,
    flt: StudyFilter | None = None, trial_ids: list[int] | None = None,
    include_steps: bool = True,
) -> dict[str, Any]:
    row = session.get(ModelVersion, model_id)
    if row is None or row.status != "ready":
        raise ReplayError("not_found", f"model {model_id} is not a ready model version",
                          "model_id", status=404)
    strategy = strategy or row.strategy or "paper"
    try:
        recommender = recommender_for(row, strategy, seed=0)
    except ValueError as exc:
        raise ReplayError("invalid", str(exc), "model_id") from None
    q = (select(TrialStep, Trial, Condition, Recording.features, Subject)
         .join(Trial, Trial.id == TrialStep.trial_id)
         .join(StudySession, StudySession.id == Trial.session_id)
         .join(Subject, Subject.id == StudySession.subject_id)
         .join(Condition, Condition.id == TrialStep.condition_id)
         .join(Recording, Recording.condition_id == Condition.id)
         .where(Recording.features.is_not(None), TrialStep.recommendation.is_not(None),
                Trial.state != "aborted")
         .order_by(Trial.id, TrialStep.index))
    q = (flt or StudyFilter()).apply(q)
    if trial_ids:
        q = q.where(Trial.id.in_(trial_ids))
    steps_out: list[dict[str, Any]] = []
    same = 0
    by_response: dict[str, dict[str, int]] = defaultdict(lambda: {"n": 0, "same": 0})
    by_trial: dict[int, dict[str, int]] = defaultdict(lambda: {"n": 0, "same": 0})
    stops = 0
    for step, trial, cond, features, subject in session.execute(q):
        ctx = StepContext(features=mean_matrix(features or {}),
                          settings=as_array({k: cond.settings[k] for k in SETTING_KEYS}),
                          locked=frozenset(trial.locked or ()), bounds=_bounds(subject),
                          step_index=step.index)
        new = recommendation_dict(recommender.recommend(ctx), row.version)
        agree = same_recommendation(new, step.recommendation)
        same += agree
        stops += bool(new.get("stop"))
        answer = step.response or "no_response"
        by_response[answer]["n"] += 1
        by_response[answer]["same"] += agree
        by_trial[trial.id]["n"] += 1
        by_trial[trial.id]["same"] += agree
        if include_steps:
            logged = step.recommendation or {}
            steps_out.append({
                "trial": trial.id, "subject": subject.code, "index": step.index,
                "logged": {"setting": logged.get("setting"), "direction": logged.get("direction"),
                           "stop": bool(logged.get("stop")), "from": logged.get("from"),
                           "to": logged.get("to"), "model_version": logged.get("model_version")},
                "replayed": {"setting": new.get("setting"), "direction": new.get("direction"),
                             "stop": bool(new.get("stop")), "from": new.get("from"),
                             "to": new.get("to")},
                "same": agree, "response": step.response,
            })
    n = sum(v["n"] for v in by_trial.values())
    order = ("agree", "disagree", "unsure", "no_response")
    return clean_json({
        "model": {"id": row.id, "version": row.version}, "strategy": strategy,
        "n_steps": n, "n_trials": len(by_trial), "same": same,
        "same_pct": 100.0 * same / n if n else None, "would_stop": stops,
        "by_response": {k: {**by_response[k],
                            "same_pct": (100.0 * by_response[k]["same"] / by_response[k]["n"]
                                         if by_response[k]["n"] else None)}
                        for k in order if k in by_response},
        "by_trial": {str(k): v for k, v in by_trial.items()},
        "steps": steps_out,
        "filter": (flt or StudyFilter()).to_dict(),
    })
