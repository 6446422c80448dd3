"""Model versions: list, inspect, activate (exactly one active at a time)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from gaitloop.db.base import utcnow
from gaitloop.db.models import ModelVersion
from gaitloop.errors import DomainError
from gaitloop.runtime import audit, events

__all__ = [
    "ModelError", "activate", "get_model", "list_models", "model_summary", "next_version",
]


class ModelError(DomainError):
    """A model version that cannot be activated (unknown, not ready)."""


def model_summary(m: ModelVersion, *, detail: bool = False) -> dict[str, Any]:
    out: dict[str, Any] = {
        "id": m.id,
        "version": m.version,
        "status": m.status,
        "active": m.active,
        "strategy": m.strategy,
        "hyperparameters": m.hyperparameters,
        "metrics": m.metrics,
        "training_snapshot": m.training_snapshot,
        "created_at": m.created_at.isoformat() if m.created_at else None,
        "activated_at": m.activated_at.isoformat() if m.activated_at else None,
        "error": m.error,
    }
    if detail:
        out["parameters"] = m.parameters
    return out


def get_model(session: Session, model_id: int) -> ModelVersion:
    """The model version ``model_id``, or ModelError 404."""
    model = session.get(ModelVersion, model_id)
    if model is None:
        raise ModelError("not_found", f"model {model_id} not found", status=404)
    return model


def list_models(session: Session) -> list[ModelVersion]:
    return list(session.scalars(select(ModelVersion).order_by(ModelVersion.version.desc())))


def next_version(session: Session) -> int:
    return int(session.scalar(select(func.max(ModelVersion.version))) or 0) + 1


def activate(session: Session, actor: Any, model_id: int) -> ModelVersion:
    model = get_model(session, model_id)
    if model.status != "ready":
        raise ModelError("not_ready", f"model v{model.version} is {model.status}", status=409)
    previous = session.scalar(select(ModelVersion).where(ModelVersion.active.is_(True)))
    if previous is not None and previous.id == model.id:
        return model
    session.execute(update(ModelVersion).where(ModelVersion.active.is_(True)).values(active=False))
    session.flush()
    model.active = True
    model.activated_at = utcnow()
    session.flush()
    audit.record(session, actor, "model.activate", "model", model.id,
                 {"active_version": previous.version if previous else None},
                 {"active_version": model.version})
    events.publish(session, events.MODELS_STREAM, "model_activated",
                   {"id": model.id, "version": model.version})
    return model
