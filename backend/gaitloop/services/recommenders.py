"""Recommenders for live trials, built from stored model versions and cached per process."""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, defer

from gaitloop.core.control import (
    MeanReversionRecommender,
    PaperRecommender,
    RandomRecommender,
    Recommendation,
    Recommender,
    StepContext,
    Visit,
)
from gaitloop.core.model import TrainedModel
from gaitloop.core.phases import PHASES
from gaitloop.core.settings import as_array
from gaitloop.db.models import (
    Condition,
    ModelVersion,
    Rating,
    Recording,
    StudySession,
    Subject,
    Trial,
    TrialStep,
)
from gaitloop.services.feature_store import mean_matrix

# strategies that read the trial's ratings and earlier visits (StepContext.ratings / history)
HISTORY_STRATEGIES = frozenset({"forward"})

__all__ = [
    "load_model",
    "recommend_for_trial",
    "recommendation_dict",
    "recommender_for",
    "trial_history",
]

_lock = threading.Lock()
_models: dict[int, TrainedModel] = {}


def load_model(row: ModelVersion) -> TrainedModel:
    """The trained model of a stored version (parsed once per process)."""
    with _lock:
        model = _models.get(row.id)
    if model is None:
        if row.parameters is None:
            raise ValueError(f"model version {row.version} has no parameters")
        model = TrainedModel.from_dict(row.parameters)
        with _lock:
            _models[row.id] = model
    return model


def recommender_for(row: ModelVersion, strategy: str, seed: int = 0) -> Recommender:
    if strategy == "paper":
        return PaperRecommender(load_model(row))
    if strategy == "forward":
        from gaitloop.core.forward import ForwardRecommender

        return ForwardRecommender(load_model(row))  # ValueError without a forward bundle
    if strategy == "mean_reversion":
        mean = row.training_snapshot.get("mean_physiological_settings")
        if mean is None:
            raise ValueError("this model version lacks the training population's mean settings")
        return MeanReversionRecommender(as_array(mean))
    if strategy == "random":
        return RandomRecommender(seed)
    raise ValueError(f"unknown strategy {strategy!r}")


def _bounds(subject: Subject) -> dict[str, tuple[float, float]] | None:
    if not subject.safety_bounds:
        return None
    out = {}
    for k, b in subject.safety_bounds.items():
        out[k] = (float(b["lo"]), float(b["hi"])) if isinstance(b, dict) else (float(b[0]),
                                                                               float(b[1]))
    return out


def json_safe(value: Any) -> Any:
    """NaN/inf → None, recursively (strategies without a reward model report NaN rewards; JSON
    has no NaN and PostgreSQL's JSON types reject it)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def recommendation_dict(rec: Recommendation, model_version: int | None) -> dict[str, Any]:
    """A JSON-ready recommendation (physical units; Δs̃ normalised, by setting key)."""
    out = json_safe(rec.to_dict())
    out["model_version"] = model_version
    if getattr(rec, "confidence", None) is not None:
        out["confidence"] = rec.confidence  # type: ignore[attr-defined]
    return out


def _phase_ratings(session: Session, condition_id: int) -> np.ndarray | None:
    """(4,) ratings of a condition in PHASES order (median over raters), None unless every phase
    is rated."""
    by_phase: dict[str, list[int]] = {}
    for r in session.scalars(select(Rating).where(Rating.condition_id == condition_id)):
        by_phase.setdefault(r.phase, []).append(int(r.value))
    if any(p.value not in by_phase for p in PHASES):
        return None
    return np.array([int(np.median(by_phase[p.value])) for p in PHASES])


def trial_history(
    session: Session, trial: Trial, step: TrialStep
) -> tuple[np.ndarray | None, tuple[Visit, ...]]:
    """(ratings of the current step's condition or None, the trial's earlier visits) — settings,
    ratings and stored mean features of every earlier step, oldest first."""
    rows = session.scalars(select(TrialStep).where(TrialStep.trial_id == trial.id,
                                                   TrialStep.index < step.index)
                           .order_by(TrialStep.index))
    visits = []
    for row in rows:
        if row.condition_id is None:
            continue
        cond = session.get(Condition, row.condition_id)
        rec = session.scalars(select(Recording).where(Recording.condition_id == cond.id)
                              .order_by(Recording.id.desc()).limit(1)).first()
        features = mean_matrix(rec.features) if rec is not None and rec.features else None
        visits.append(Visit(as_array(cond.settings), _phase_ratings(session, cond.id), features))
    now = None if step.condition_id is None else _phase_ratings(session, step.condition_id)
    return now, tuple(visits)


def recommend_for_trial(
    session: Session, trial: Trial, step: TrialStep, features: np.ndarray
) -> dict[str, Any]:
    """The trial strategy's recommendation for raw mean-of-legs features (4, 12)."""
    # the row without its (large) parameters and metrics: load_model parses them once per
    # process, so they are read from the database only on its first use
    row = session.scalar(select(ModelVersion)
                         .options(defer(ModelVersion.parameters), defer(ModelVersion.metrics))
                         .where(ModelVersion.id == trial.model_id))
    subject = session.get(Subject, session.get(StudySession, trial.session_id).subject_id)
    ratings, history = (trial_history(session, trial, step) if trial.strategy in HISTORY_STRATEGIES
                        else (None, ()))
    rec = recommender_for(row, trial.strategy, seed=trial.id * 1000 + step.index).recommend(
        StepContext(
            features=features,
            settings=as_array(trial.current_settings),
            locked=frozenset(trial.locked or ()),
            bounds=_bounds(subject),
            step_index=step.index,
            ratings=ratings,
            history=history,
        )
    )
    return recommendation_dict(rec, row.version)
