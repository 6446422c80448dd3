"""The ``evaluate`` job: Tables III–V (paper §V) by cross-validation on a model's training data.

Params: ``model_id`` (default: the active model), ``splits`` (K, default 20; the paper used 500),
``seed``, ``levels`` (default [3, 2]), ``workers`` (default 1: the job worker is already a
process of its own), ``sessions`` (override the model's training sessions). The model version's
own hyperparameters (λ1, λ2, λ3, α, β, ε) are used, and its training snapshot says which
data-collection sessions it was trained on, so the evaluation reproduces that model's data.

Progress messages are core's (:func:`gaitloop.core.crossval.time_left_message`): after the first
splits "d/K splits, about T s left (K splits: about E s with W workers)", so the UI shows the
estimate of the whole run and then the time left.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core.crossval import cross_validate
from gaitloop.core.model import Hyperparameters
from gaitloop.db.models import Job, ModelVersion
from gaitloop.errors import DomainError
from gaitloop.exports.study_tables import clean_json
from gaitloop.learning.datasets import load_training_data
from gaitloop.runtime import audit, jobs
from gaitloop.runtime.audit import Actor

__all__ = ["EvaluationError", "request_evaluation", "resolve_model", "run_evaluation",
           "run_evaluation_job"]


class EvaluationError(DomainError):
    """The model version to evaluate is missing (``not_found`` / ``no_active_model``) or not
    ready."""


def resolve_model(session: Session, model_id: int | None) -> ModelVersion:
    if model_id is None:
        row = session.scalar(select(ModelVersion).where(ModelVersion.active.is_(True)))
        if row is None:
            raise EvaluationError("no_active_model", "no active model: name a model_id",
                                  "model_id", status=409)
    else:
        row = session.get(ModelVersion, model_id)
        if row is None:
            raise EvaluationError("not_found", f"model {model_id} not found", "model_id",
                                  status=404)
    if row.status != "ready":
        code, status = ("not_found", 404) if model_id else ("no_active_model", 409)
        raise EvaluationError(code, f"model version {row.version} is {row.status}, not ready",
                              "model_id", status=status)
    return row


def request_evaluation(db: Session, runner: jobs.JobRunner, actor: Actor,
                       params: dict[str, Any]) -> Job:
    """Queue an ``evaluate`` job (audited) for ``params`` (those of ``POST /study/evaluate``)
    on the model version ``params["model_id"]`` — the active one if None; it runs once the
    caller commits."""
    levels = params.get("levels") or []
    if not set(levels) <= {2, 3} or not levels:
        raise EvaluationError("invalid", "levels must be 3 and/or 2", "levels")
    row = resolve_model(db, params.get("model_id"))
    params = {**params, "model_id": row.id}
    job = jobs.create_job(db, runner, "evaluate", params, actor.user_id)
    audit.record(db, actor, "study.evaluate_requested", "job", job.id, None, params)
    return job


def run_evaluation(factory: sessionmaker[Session], params: dict[str, Any], progress) -> dict[str, Any]:

    progress(0.01, "loading training data")
    with factory() as session:
        row = resolve_model(session, params.get("model_id"))
        sessions = params.get("sessions") or (row.training_snapshot or {}).get("sessions")
        dataset, snapshot = load_training_data(session, sessions)
        hyper = Hyperparameters.from_dict(row.hyperparameters or {})
        model = {"id": row.id, "version": row.version}
    splits = int(params.get("splits") or 20)
    levels = tuple(int(v) for v in (params.get("levels") or (3, 2)))
    progress(0.05, f"{splits} splits on {snapshot['n_samples']} samples")
    result = cross_validate(
        dataset, splits=splits, seed=int(params.get("seed") or 0), levels=levels,
        workers=int(params.get("workers") or 1), hyper=hyper,
        progress=lambda f, m: progress(0.05 + 0.94 * f, m or "cross-validating"))
    return clean_json({"model": model, "snapshot": snapshot, **result})


def run_evaluation_job(factory: sessionmaker[Session], job: Job, progress) -> dict[str, Any]:
    return run_evaluation(factory, dict(job.params), progress)
