"""Stored study exports: the files an export job wrote, kept in the database in chunks.

Why the database and not the data directory: with several app processes (and job workers on
other machines) on PostgreSQL, any process must be able to serve a download that any worker
wrote, and a file on one machine's disk is not reachable from another. Chunks (rows of at most
:data:`gaitloop.exports.export_job.CHUNK_BYTES`) let a download stream one row at a time
instead of loading one large value.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import (
    BigInteger,
    Boolean,
    CheckConstraint,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
)
from sqlalchemy.orm import Mapped, mapped_column

from gaitloop.db.base import Base, JSONType, UTCDateTime, utcnow


class StudyExport(Base):
    """One requested export: who asked, the filter, the job writing it; once the job succeeded,
    its size, SHA-256 and expiry (``sha256`` is set only together with every chunk)."""

    __tablename__ = "study_exports"
    __table_args__ = (
        CheckConstraint("format IN ('zip', 'json')", name="format"),
        Index("ix_study_exports_created_at", "created_at"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id", ondelete="SET NULL"),
                                               unique=True)
    format: Mapped[str] = mapped_column(String(8), default="zip")
    signals: Mapped[bool] = mapped_column(Boolean, default=True)
    filter: Mapped[dict[str, Any]] = mapped_column(JSONType, default=dict)
    filename: Mapped[str] = mapped_column(String(128))
    sha256: Mapped[str | None] = mapped_column(String(64), doc="hex digest of the whole file")
    size_bytes: Mapped[int | None] = mapped_column(BigInteger)
    n_chunks: Mapped[int] = mapped_column(Integer, default=0)
    n_signals: Mapped[int | None] = mapped_column(Integer, doc="signal files in the zip")
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    ready_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime)
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))


class StudyExportChunk(Base):
    """Bytes ``seq * CHUNK_BYTES …`` of an export's file."""

    __tablename__ = "study_export_chunks"

    export_id: Mapped[int] = mapped_column(
        ForeignKey("study_exports.id", ondelete="CASCADE"), primary_key=True)
    seq: Mapped[int] = mapped_column(Integer, primary_key=True)
    data: Mapped[bytes] = mapped_column(LargeBinary)
