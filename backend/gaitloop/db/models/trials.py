"""Closed-loop trials, their steps (recommendation → response → applied change) and live events."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    Boolean,
    CheckConstraint,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from gaitloop.db.base import Base, JSONType, UTCDateTime, utcnow


class Trial(Base):
    """A live trial in a closed-loop session, driven by one model version and strategy."""

    __tablename__ = "trials"
    __table_args__ = (
        CheckConstraint("device IN ('virtual', 'external')", name="device"),
        CheckConstraint("state IN ('running', 'finished', 'aborted')", name="state"),
        CheckConstraint("scenario IS NULL OR (scenario BETWEEN 1 AND 10)", name="scenario"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(
        ForeignKey("sessions.id", ondelete="RESTRICT"), index=True
    )
    model_id: Mapped[int | None] = mapped_column(ForeignKey("models.id", ondelete="RESTRICT"))
    strategy: Mapped[str] = mapped_column(String(32), default="paper")
    device: Mapped[str] = mapped_column(String(16))
    scenario: Mapped[int | None] = mapped_column(Integer)
    speedup: Mapped[float] = mapped_column(default=1.0)
    state: Mapped[str] = mapped_column(String(16), default="running")
    initial_settings: Mapped[dict[str, Any]] = mapped_column(JSONType)
    current_settings: Mapped[dict[str, Any]] = mapped_column(JSONType)
    locked: Mapped[list[str]] = mapped_column(JSONType, default=list)
    outcome: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    started_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))


class TrialStep(Base):
    """One adaptation: the measurement, what was recommended, the response, what was applied."""

    __tablename__ = "trial_steps"
    __table_args__ = (
        UniqueConstraint("trial_id", "index"),
        UniqueConstraint("trial_id", "response_client_id"),
        CheckConstraint(
            "response IS NULL OR response IN ('agree', 'disagree', 'unsure')", name="response"
        ),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="RESTRICT"), index=True)
    index: Mapped[int] = mapped_column(Integer)
    condition_id: Mapped[int | None] = mapped_column(
        ForeignKey("conditions.id", ondelete="RESTRICT")
    )
    model_id: Mapped[int | None] = mapped_column(ForeignKey("models.id", ondelete="RESTRICT"))
    strategy: Mapped[str] = mapped_column(String(32), default="paper")
    measured_features: Mapped[list[list[float]] | None] = mapped_column(
        JSONType, doc="(4, 12) raw mean-of-legs features of the step's measured walk, PHASES order"
    )
    recommendation: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    algorithm_stop: Mapped[bool] = mapped_column(Boolean, default=False)
    response: Mapped[str | None] = mapped_column(String(8))
    response_reason: Mapped[str | None] = mapped_column(Text)
    response_client_id: Mapped[str | None] = mapped_column(String(64))
    response_user_id: Mapped[int | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL")
    )
    response_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    applied_settings: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    applied_change: Mapped[dict[str, Any] | None] = mapped_column(
        JSONType, doc="{setting, from, to}; may differ from the recommendation"
    )
    applied_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    applied_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    ratings_sum: Mapped[int | None] = mapped_column(Integer)
    therapist_physiological: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Event(Base):
    """A pushed live event. The autoincrement id is the SSE event id (monotonic, replayable)."""

    __tablename__ = "events"
    __table_args__ = (Index("ix_events_stream_id", "stream", "id"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    stream: Mapped[str] = mapped_column(String(48), doc="e.g. trial:12 or job:3")
    kind: Mapped[str] = mapped_column(String(32))
    payload: Mapped[dict[str, Any]] = mapped_column(JSONType, default=dict)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
