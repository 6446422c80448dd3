"""A trial as a client draws it: the trial, its subject, model and every step, as one JSON-ready
dict (``GET /trials/{id}`` and the SSE ``state`` event). Read-only; the units of work that change
a trial are in :mod:`gaitloop.trials.actions`."""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.core.settings import FIXED_DEFAULTS
from gaitloop.db.models import ModelVersion, StudySession, Subject, Trial, TrialStep, User
from gaitloop.db.rows import existing
from gaitloop.trials.actions import _steps, _trial

__all__ = ["trial_list", "trial_state"]


def _step_state(s: TrialStep, usernames: dict[int, str]) -> dict[str, Any]:
    return {
        "index": s.index,
        "condition_id": s.condition_id,
        "model_id": s.model_id,
        "strategy": s.strategy,
        "measured": s.measured_features is not None,
        "recommendation": s.recommendation,
        "algorithm_stop": s.algorithm_stop,
        "response": s.response,
        "response_reason": s.response_reason,
        "response_by": usernames.get(s.response_user_id) if s.response_user_id else None,
        "response_at": s.response_at.isoformat() if s.response_at else None,
        "applied_settings": s.applied_settings,
        "applied_change": s.applied_change,
        "applied_at": s.applied_at.isoformat() if s.applied_at else None,
        "ratings_sum": s.ratings_sum,
        "therapist_physiological": s.therapist_physiological,
    }


def trial_state(session: Session, trial_id: int) -> dict[str, Any]:
    """Everything a client needs to draw a trial (also the SSE ``state`` event)."""
    trial = _trial(session, trial_id, running=False)
    visit = existing(session, StudySession, trial.session_id)
    subject = existing(session, Subject, visit.subject_id)
    steps = _steps(session, trial.id)
    ids = {s.response_user_id for s in steps if s.response_user_id}
    usernames = dict(session.execute(select(User.id, User.username).where(User.id.in_(ids))).all()) \
        if ids else {}
    model = session.get(ModelVersion, trial.model_id) if trial.model_id else None
    current = steps[-1] if steps else None
    if trial.state != "running":
        phase = "finished"
    elif current is None or current.measured_features is None and current.recommendation is None:
        phase = "measuring"
    elif current.recommendation is None:
        phase = "awaiting_ratings"
    else:
        phase = "awaiting_response"
    return {
        "id": trial.id,
        "state": trial.state,
        "phase": phase,
        "subject": {"id": subject.id, "code": subject.code, "height_cm": subject.height_cm,
                    "weight_kg": subject.weight_kg, "safety_bounds": subject.safety_bounds},
        "session_id": trial.session_id,
        "device": trial.device,
        "scenario": trial.scenario,
        "speedup": trial.speedup,
        "strategy": trial.strategy,
        "model": {"id": model.id, "version": model.version} if model else None,
        "initial_settings": trial.initial_settings,
        "current_settings": trial.current_settings,
        "fixed_settings": dict(FIXED_DEFAULTS),
        "steps": [_step_state(s, usernames) for s in steps],
        "outcome": trial.outcome,
        "started_at": trial.started_at.isoformat() if trial.started_at else None,
        "finished_at": trial.finished_at.isoformat() if trial.finished_at else None,
    }


def trial_list(session: Session, subject_id: int | None = None,
               limit: int = 100) -> list[dict[str, Any]]:
    """Trials newest first (``limit`` clamped to 1–1000), of one subject if given."""
    q = select(Trial, Subject.code).join(StudySession, StudySession.id == Trial.session_id).join(
        Subject, Subject.id == StudySession.subject_id).order_by(Trial.id.desc()).limit(
        min(max(limit, 1), 1000))
    if subject_id is not None:
        q = q.where(Subject.id == subject_id)
    return [{"id": t.id, "subject": code, "state": t.state, "device": t.device,
             "scenario": t.scenario, "strategy": t.strategy, "model_id": t.model_id,
             "started_at": t.started_at.isoformat() if t.started_at else None,
             "outcome": t.outcome} for t, code in session.execute(q)]
