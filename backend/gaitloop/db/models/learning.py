"""Trained model versions and background jobs."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    Boolean,
    CheckConstraint,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    text,
)
from sqlalchemy.orm import Mapped, mapped_column

from gaitloop.db.base import Base, JSONType, UTCDateTime, utcnow


class ModelVersion(Base):
    """A trained reward + steady-state model. At most one row is active."""

    __tablename__ = "models"
    __table_args__ = (
        CheckConstraint("status IN ('training', 'ready', 'failed')", name="status"),
        Index(
            "uq_models_active",
            "active",
            unique=True,
            sqlite_where=text("active"),
            postgresql_where=text("active"),
        ),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    version: Mapped[int] = mapped_column(Integer, unique=True)
    status: Mapped[str] = mapped_column(String(16), default="training")
    active: Mapped[bool] = mapped_column(Boolean, default=False)
    strategy: Mapped[str] = mapped_column(String(32), default="paper")
    hyperparameters: Mapped[dict[str, Any]] = mapped_column(JSONType, default=dict)
    training_snapshot: Mapped[dict[str, Any]] = mapped_column(
        JSONType, default=dict, doc="which sessions, conditions and ratings were used"
    )
    parameters: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    metrics: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    error: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    activated_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


#: A job's statuses, in lifecycle order; a job in one of the final ones never changes again.
JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
JOB_FINAL_STATUSES = frozenset({"succeeded", "failed", "cancelled"})
#: What the UI calls each status (GET /meta).
JOB_STATUS_LABELS: dict[str, str] = {"queued": "Queued", "running": "Running",
                                     "succeeded": "Done", "failed": "Failed",
                                     "cancelled": "Cancelled"}
assert tuple(JOB_STATUS_LABELS) == JOB_STATUSES and JOB_FINAL_STATUSES <= set(JOB_STATUSES)


class Job(Base):
    """Long work run outside a request (training, evaluation), with progress 0–1."""

    __tablename__ = "jobs"
    __table_args__ = (
        CheckConstraint(
            f"status IN ({', '.join(repr(s) for s in JOB_STATUSES)})", name="status"
        ),
        CheckConstraint("progress >= 0 AND progress <= 1", name="progress"),
        Index("ix_jobs_status", "status"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    kind: Mapped[str] = mapped_column(String(32))
    status: Mapped[str] = mapped_column(String(16), default="queued")
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    message: Mapped[str] = mapped_column(String(255), default="")
    params: Mapped[dict[str, Any]] = mapped_column(JSONType, default=dict)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    error: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    worker: Mapped[str | None] = mapped_column(
        String(128), doc="the process running it, host:pid:start (see jobs.worker_identity)")
