"""Study data: subjects, sessions, conditions (one setting combination walked), recordings, ratings.

Study data is never deleted by cascade: foreign keys from ratings, recordings and conditions use
RESTRICT, so a subject or session with data cannot be removed by accident.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    CheckConstraint,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from gaitloop.db.base import Base, JSONType, UTCDateTime, utcnow


class Subject(Base):
    """A pseudonymous participant; no names or other direct identifiers are stored."""

    __tablename__ = "subjects"
    __table_args__ = (
        CheckConstraint("sex IN ('female', 'male', 'other', 'unknown')", name="sex"),
        CheckConstraint("height_cm > 0 AND weight_kg > 0 AND age_years >= 0", name="body"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    code: Mapped[str] = mapped_column(String(32), unique=True)
    height_cm: Mapped[float] = mapped_column(Float)
    weight_kg: Mapped[float] = mapped_column(Float)
    age_years: Mapped[int] = mapped_column(Integer)
    sex: Mapped[str] = mapped_column(String(8), default="unknown")
    safety_bounds: Mapped[dict[str, Any]] = mapped_column(JSONType, default=dict)
    physiological_settings: Mapped[dict[str, Any] | None] = mapped_column(
        JSONType, doc="initial physiological gait (IPG) settings found by the therapist"
    )
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))


#: A session's kinds, and what the UI calls them (GET /meta).
SESSION_KINDS = ("data_collection", "closed_loop")
SESSION_KIND_LABELS: dict[str, str] = {"data_collection": "data collection",
                                       "closed_loop": "closed loop"}
assert tuple(SESSION_KIND_LABELS) == SESSION_KINDS


class StudySession(Base):
    """One visit of a subject: data collection (rated conditions) or a closed-loop trial."""

    __tablename__ = "sessions"
    __table_args__ = (
        CheckConstraint(f"kind IN ({', '.join(repr(k) for k in SESSION_KINDS)})", name="kind"),
        CheckConstraint("status IN ('open', 'finished', 'aborted')", name="status"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    subject_id: Mapped[int] = mapped_column(
        ForeignKey("subjects.id", ondelete="RESTRICT"), index=True
    )
    kind: Mapped[str] = mapped_column(String(16))
    status: Mapped[str] = mapped_column(String(16), default="open")
    operator_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    protocol: Mapped[str | None] = mapped_column(String(32), doc="e.g. table8")
    ipg_settings: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    fixed_settings: Mapped[dict[str, Any]] = mapped_column(JSONType, default=dict)
    hardware_notes: Mapped[str] = mapped_column(Text, default="")
    source: Mapped[str] = mapped_column(String(16), default="clinic", doc="clinic | simulator")
    started_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow, index=True)
    ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class Condition(Base):
    """One setting combination walked in a session (a protocol set or a trial step)."""

    __tablename__ = "conditions"
    __table_args__ = (UniqueConstraint("session_id", "index"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    session_id: Mapped[int] = mapped_column(
        ForeignKey("sessions.id", ondelete="RESTRICT"), index=True
    )
    index: Mapped[int] = mapped_column(Integer)
    settings: Mapped[dict[str, Any]] = mapped_column(
        JSONType, doc="all nine settings in physical units, by key"
    )
    protocol_set: Mapped[int | None] = mapped_column(Integer, doc="Table VIII set number")
    label: Mapped[str] = mapped_column(String(128), default="")
    plan: Mapped[dict[str, Any] | None] = mapped_column(
        JSONType, doc="protocol target: deviation, requested values, clipped settings"
    )
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    steady_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    ended_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class Recording(Base):
    """The measured signals of one condition, compressed, with a checksum and its features."""

    __tablename__ = "recordings"
    __table_args__ = (
        CheckConstraint("source IN ('device', 'upload', 'simulator')", name="source"),
        CheckConstraint("sample_rate >= 100", name="sample_rate"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    condition_id: Mapped[int] = mapped_column(
        ForeignKey("conditions.id", ondelete="RESTRICT"), unique=True
    )
    source: Mapped[str] = mapped_column(String(16))
    sample_rate: Mapped[float] = mapped_column(Float)
    n_samples: Mapped[int] = mapped_column(Integer)
    channels: Mapped[list[str]] = mapped_column(JSONType, doc="channel names in storage order")
    data: Mapped[bytes] = mapped_column(LargeBinary, doc="zlib-compressed little-endian float32")
    sha256: Mapped[str] = mapped_column(String(64), doc="checksum of the uncompressed data")
    features: Mapped[dict[str, Any] | None] = mapped_column(
        JSONType, doc="per phase, per leg, the 12 features of Table II"
    )
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class ChannelMap(Base):
    """A saved channel map for recording uploads: ``{file column: gaitloop channel}``.

    ``scope`` is ``device`` (the map of one robot adapter's files; ``device_id`` is its service
    token) or ``site`` (``device_id`` empty). An upload names a map by ``name``.
    """

    __tablename__ = "channel_maps"
    __table_args__ = (
        CheckConstraint("scope IN ('device', 'site')", name="scope"),
        CheckConstraint("(scope = 'device' AND device_id IS NOT NULL) OR "
                        "(scope = 'site' AND device_id IS NULL)", name="device"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    scope: Mapped[str] = mapped_column(String(8))
    device_id: Mapped[int | None] = mapped_column(
        ForeignKey("service_tokens.id", ondelete="CASCADE"), index=True
    )
    mapping: Mapped[dict[str, str]] = mapped_column(JSONType, doc="{file column: channel}")
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class Rating(Base):
    """One rater's rating of one phase of one condition (1–3, paper §IV-B).

    A correction overwrites ``value`` and increments ``version``; the audit trail keeps every
    earlier value.
    """

    __tablename__ = "ratings"
    __table_args__ = (
        UniqueConstraint("condition_id", "rater_id", "phase"),
        CheckConstraint("value BETWEEN 1 AND 3", name="value"),
        CheckConstraint("phase IN ('HS', 'MS', 'TO', 'MSW')", name="phase"),
        Index("ix_ratings_rater", "rater_id"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    condition_id: Mapped[int] = mapped_column(
        ForeignKey("conditions.id", ondelete="RESTRICT"), index=True
    )
    rater_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="RESTRICT"))
    phase: Mapped[str] = mapped_column(String(3))
    value: Mapped[int] = mapped_column(Integer)
    version: Mapped[int] = mapped_column(Integer, default=1)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
