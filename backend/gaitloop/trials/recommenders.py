"""Recommenders for live trials, built from stored model versions and cached per process."""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session, defer

from gaitloop.core.control import Recommendation, Recommender, StepContext, Visit
from gaitloop.core.forward import ForwardRecommender
from gaitloop.core.model import TrainedModel
from gaitloop.core.phases import PHASES
from gaitloop.core.protocol import READS_RATINGS
from gaitloop.core.settings import as_array
from gaitloop.core.strategies import MeanReversionRecommender, PaperRecommender, RandomRecommender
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
from gaitloop.db.rows import existing
from gaitloop.formats.feature_json import mean_matrix
from gaitloop.study.subjects import parse_bounds

__all__ = [
    "TrialContext",
    "load_model",
    "phase_ratings",
    "recommend",
    "recommendation_dict",
    "recommender_for",
    "trial_context",
    "trial_history",
]

_lock = threading.Lock()
_models: dict[tuple[int, int, Any], TrainedModel] = {}


def load_model(row: ModelVersion) -> TrainedModel:
    """The trained model of a stored version (parsed once per process; a stored version never
    changes, and the key also holds its number and creation time, so a process that opens
    several databases, as the tests do, never mixes their versions up)."""
    key = (row.id, row.version, row.created_at)
    with _lock:
        model = _models.get(key)
    if model is None:
        if row.parameters is None:
            raise ValueError(f"model version {row.version} has no parameters")
        model = TrainedModel.from_dict(row.parameters)
        with _lock:
            _models[key] = model
    return model


def recommender_for(row: ModelVersion, strategy: str, seed: int = 0) -> Recommender:
    if strategy == "paper":
        return PaperRecommender(load_model(row))
    if strategy == "forward":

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
    return parse_bounds(subject.safety_bounds) or None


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
        out["confidence"] = rec.confidence
    return out


def phase_ratings(session: Session, condition_id: int) -> np.ndarray | None:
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
    ratings (median over raters) and measured mean-of-legs features of every earlier step, oldest
    first. The features are those the step's recommendation was computed from (kept on the
    step, exactly as measured), so a strategy sees the same history in every process."""
    rows = session.scalars(select(TrialStep).where(TrialStep.trial_id == trial.id,
                                                   TrialStep.index < step.index)
                           .order_by(TrialStep.index))
    visits = []
    for row in rows:
        if row.condition_id is None:
            continue
        cond = existing(session, Condition, row.condition_id)
        features = (None if row.measured_features is None
                    else np.asarray(row.measured_features, dtype=float))
        if features is None:  # steps measured before the features were kept on the step
            rec = session.scalars(select(Recording).where(Recording.condition_id == cond.id)
                                  .order_by(Recording.id.desc()).limit(1)).first()
            features = mean_matrix(rec.features) if rec is not None and rec.features else None
        visits.append(Visit(as_array(cond.settings), phase_ratings(session, cond.id), features))
    now = None if step.condition_id is None else phase_ratings(session, step.condition_id)
    return now, tuple(visits)


@dataclass(frozen=True)
class TrialContext:
    """What a live trial's recommendation needs, read in one query (:func:`trial_context`)."""

    trial_id: int
    model_id: int
    strategy: str
    settings: dict[str, float]  # the trial's current (adapted) settings, physical units
    locked: tuple[str, ...]
    safety_bounds: dict[str, Any] | None
    height_cm: float | None  # the subject's recorded height and weight (forward's IPG estimate)
    weight_kg: float | None
    step_id: int
    step_index: int  # the trial's latest step
    condition_id: int | None
    awaiting: bool  # the trial runs and its latest step has no recommendation yet
    measured_features: np.ndarray | None  # (4, 12) once the step's walk was measured

    @property
    def reads_ratings(self) -> bool:
        """The trial's strategy reads the current walk's ratings (it waits for them)."""
        return self.strategy in READS_RATINGS


_CONTEXT = (
    select(Trial.model_id, Trial.strategy, Trial.current_settings, Trial.locked, Trial.state,
           Subject.safety_bounds, Subject.height_cm, Subject.weight_kg, TrialStep.id,
           TrialStep.index, TrialStep.condition_id, TrialStep.recommendation.is_(None),
           TrialStep.measured_features)
    .join(StudySession, StudySession.id == Trial.session_id)
    .join(Subject, Subject.id == StudySession.subject_id)
    .join(TrialStep, TrialStep.trial_id == Trial.id)
    .where(Trial.id == bindparam("trial_id"))
    .order_by(TrialStep.index.desc())
    .limit(1)
)  # built once: it runs on every completed measurement


def trial_context(session: Session, trial_id: int) -> TrialContext | None:
    """The trial's latest step and what its recommendation needs (None: no such trial)."""
    row = session.execute(_CONTEXT, {"trial_id": trial_id}).first()
    if row is None:
        return None
    (model_id, strategy, settings, locked, state, bounds, height, weight, step_id, index, cond_id,
     empty, measured) = row
    if model_id is None:  # every trial starts with a model version (start_trial)
        raise LookupError(f"trial {trial_id} has no model version")
    return TrialContext(trial_id, model_id, strategy, dict(settings), tuple(locked or ()), bounds,
                        height, weight, step_id, index, cond_id, state == "running" and bool(empty),
                        None if measured is None else np.asarray(measured, dtype=float))


@dataclass(frozen=True)
class _ModelInfo:
    """The parts of a stored model version a live recommendation reads (immutable once
    trained); its parameters are parsed once by :func:`load_model`."""

    id: int
    version: int
    training_snapshot: dict[str, Any]
    created_at: Any = None
    parameters: None = None


_infos: dict[int, _ModelInfo] = {}


def _model_info(session: Session, model_id: int) -> _ModelInfo:
    info = _infos.get(model_id)
    if info is None:
        row = session.scalar(select(ModelVersion).options(defer(ModelVersion.metrics))
                             .where(ModelVersion.id == model_id))
        if row is None:
            raise ValueError(f"model {model_id} not found")
        if row.parameters is not None:
            load_model(row)
        info = _ModelInfo(row.id, row.version, dict(row.training_snapshot or {}), row.created_at)
        with _lock:
            _infos[model_id] = info
    return info


def recommend(session: Session, ctx: TrialContext, features: np.ndarray, *,
              with_ratings: bool = True) -> dict[str, Any]:
    """The trial strategy's recommendation for raw mean-of-legs features (4, 12).

    Strategies that read ratings (:data:`~gaitloop.core.protocol.READS_RATINGS`) get the current
    walk's ratings (unless ``with_ratings`` is False: the clinician asked without them) and the
    trial's earlier visits, as ``simulate trials`` gives them; the result's ``with_ratings``
    says which (None for strategies that do not read them). Reads nothing for the other
    strategies once the model version is cached.
    """
    model = _model_info(session, ctx.model_id)
    ratings, history = _history(session, ctx) if ctx.reads_ratings else (None, ())
    if not with_ratings:
        ratings = None
    bounds = parse_bounds(ctx.safety_bounds) or None
    rec = recommender_for(model, ctx.strategy,  # type: ignore[arg-type]
                          seed=ctx.trial_id * 1000 + ctx.step_index).recommend(
        StepContext(
            features=features,
            settings=as_array(ctx.settings),
            locked=frozenset(ctx.locked),
            bounds=bounds,
            step_index=ctx.step_index,
            ratings=ratings,
            history=history,
            height_m=None if ctx.height_cm is None else float(ctx.height_cm) / 100.0,
            mass_kg=None if ctx.weight_kg is None else float(ctx.weight_kg),
        )
    )
    out = recommendation_dict(rec, model.version)
    out["with_ratings"] = (ratings is not None) if ctx.reads_ratings else None
    return out


def _history(session: Session, ctx: TrialContext) -> tuple[np.ndarray | None, tuple[Visit, ...]]:
    trial = existing(session, Trial, ctx.trial_id)
    step = existing(session, TrialStep, ctx.step_id)
    return trial_history(session, trial, step)
