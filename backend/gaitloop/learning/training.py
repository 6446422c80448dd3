"""The ``train_model`` job: load the training data, fit the method, store a new model version."""

from __future__ import annotations

from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core.forward import train_forward
from gaitloop.core.model import Hyperparameters, train_model
from gaitloop.core.protocol import DEFAULT_STRATEGY
from gaitloop.db.models import Job, ModelVersion
from gaitloop.errors import DomainError
from gaitloop.learning.datasets import load_training_data
from gaitloop.learning.model_versions import activate as activate_model
from gaitloop.learning.model_versions import next_version
from gaitloop.runtime import audit, events, jobs
from gaitloop.runtime.audit import Actor

__all__ = ["HYPERPARAMETER_KEYS", "get_job", "request_training", "run_training_job",
           "train_and_store"]

HYPERPARAMETER_KEYS = ("levels", "l1_quadratic", "l1_linear", "l1_steady", "alpha", "beta", "eps")


def request_training(db: Session, runner: jobs.JobRunner, actor: Actor,
                     params: dict[str, Any]) -> Job:
    """Queue a ``train_model`` job with ``params`` (audited); it runs once the caller commits."""
    job = jobs.create_job(db, runner, "train_model", params, actor.user_id)
    audit.record(db, actor, "model.train_requested", "job", job.id, None, params)
    return job


def get_job(db: Session, job_id: int) -> Job:
    """The job ``job_id`` (of any kind), or DomainError 404."""
    job = db.get(Job, job_id)
    if job is None:
        raise DomainError("not_found", f"job {job_id} not found", status=404)
    return job


def hyperparameters_from(params: dict[str, Any]) -> Hyperparameters:
    given = {k: params[k] for k in HYPERPARAMETER_KEYS if params.get(k) is not None}
    return Hyperparameters(**given)


def _hyper_dict(h: Hyperparameters) -> dict[str, Any]:
    return h.to_dict()


def train_and_store(
    factory: sessionmaker[Session],
    params: dict[str, Any],
    progress,
    created_by_id: int | None = None,
    activate: bool = False,
) -> ModelVersion:
    """Train on the database's rated recordings and store (optionally activate) a version."""
    hyper = hyperparameters_from(params)
    progress(0.02, "loading training data")
    with factory() as session:
        dataset, snapshot = load_training_data(session, params.get("sessions"))
    progress(0.08, f"fitting on {snapshot['n_samples']} samples of "
                   f"{len(snapshot['subjects'])} subjects")
    strategy = params.get("strategy") or DEFAULT_STRATEGY
    with_forward = bool(params.get("forward")) or strategy == "forward"
    if with_forward and len(snapshot["subjects"]) < 2:
        raise ValueError("the forward strategy resamples subjects for its ensemble: it needs "
                         "rated data of at least 2 subjects (train with strategy 'paper' "
                         "until then)")
    share = 0.45 if with_forward else 0.87
    def fitting(f: float, m: str = "") -> None:
        progress(0.08 + share * f, m)

    model = train_model(dataset, hyper, progress=fitting)
    if with_forward:

        progress(0.55, "fitting the forward model and its bootstrap ensemble")
        model = train_forward(dataset, model, seed=int(params.get("seed", 0)))
    metrics = getattr(model, "metrics", None)
    parameters = model.to_dict()
    for attempt in range(_VERSION_ATTEMPTS):
        try:
            return _store(factory, hyper, strategy, snapshot, parameters, metrics, created_by_id,
                          activate)
        except IntegrityError:
            # two jobs finishing at once on PostgreSQL read the same highest version number;
            # the second one's unique version is refused, and it numbers again
            if attempt == _VERSION_ATTEMPTS - 1:
                raise
    raise AssertionError("unreachable")


_VERSION_ATTEMPTS = 5


def _store(factory: sessionmaker[Session], hyper: Hyperparameters, strategy: str,
           snapshot: dict[str, Any], parameters: dict[str, Any], metrics: Any,
           created_by_id: int | None, activate: bool) -> ModelVersion:
    """Store a trained model as the next version (one transaction)."""
    with factory.begin() as session:
        row = ModelVersion(
            version=next_version(session), status="ready", strategy=strategy,
            hyperparameters=_hyper_dict(hyper), training_snapshot=snapshot,
            parameters=parameters, metrics=metrics if isinstance(metrics, dict) else None,
            created_by_id=created_by_id,
        )
        session.add(row)
        session.flush()
        audit.record(session, "system", "model.train", "model", row.id, None,
                     {"version": row.version, "hyperparameters": row.hyperparameters,
                      "n_samples": snapshot["n_samples"]})
        if activate:

            activate_model(session, "system", row.id)
        events.publish(session, events.MODELS_STREAM, "model_ready",
                       {"id": row.id, "version": row.version})
    return row


def run_training_job(factory: sessionmaker[Session], job: Job, progress) -> dict[str, Any]:
    row = train_and_store(factory, dict(job.params), progress, job.created_by_id)
    with factory.begin() as session:
        events.publish(session, events.job_stream(job.id), "model_ready",
                       {"id": row.id, "version": row.version})
    return {"model_id": row.id, "version": row.version}
