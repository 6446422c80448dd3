"""Model versions: list, inspect, activate (exactly one active at a time)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from gaitloop.db.base import utcnow
from gaitloop.db.models import ModelVersion
from gaitloop.runtime import audit, events

__all__ = ["ModelError", "activate", "list_models", "model_summary", "next_version"]


class ModelError(Exception):
    def __init__(self, status: int, code: str, message: str) -> None:
        super().__init__(message)
        self.status, self.code, self.message = status, code, message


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


def list_models(session: Session) -> list[ModelVersion]:
    return list(session.scalars(select(ModelVersion).order_by(ModelVersion.version.desc())))


def next_version(session: Session) -> int:
    return int(session.scalar(select(func.max(ModelVersion.version))) or 0) + 1


def activate(session: Session, actor: Any, model_id: int) -> ModelVersion:
    model = session.get(ModelVersion, model_id)
    if model is None:
        raise ModelError(404, "not_found", f"model {model_id} not found")
    if model.status != "ready":
        raise ModelError(409, "not_ready", f"model v{model.version} is {model.status}")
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
