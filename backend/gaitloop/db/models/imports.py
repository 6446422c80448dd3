"""Study imports: one row per manifest import (command line or researcher UI)."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import CheckConstraint, ForeignKey, Integer, LargeBinary, String
from sqlalchemy.orm import Mapped, mapped_column

from gaitloop.db.base import Base, JSONType, UTCDateTime, utcnow


class StudyImport(Base):
    """A study brought in from a manifest (docs/study-import.md).

    ``digest`` is the SHA-256 over the manifest and every file it names, set when the import
    was written; a second import with the same digest is a no-op. ``upload`` holds the zip a
    researcher uploaded until its job has run (then it is cleared).
    """

    __tablename__ = "study_imports"
    __table_args__ = (
        CheckConstraint(
            "status IN ('queued', 'running', 'imported', 'unchanged', 'refused', 'failed')",
            name="status"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    filename: Mapped[str] = mapped_column(String(255))
    status: Mapped[str] = mapped_column(String(16), default="queued")
    digest: Mapped[str | None] = mapped_column(String(64), unique=True)
    upload: Mapped[bytes | None] = mapped_column(LargeBinary)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSONType)
    problems: Mapped[list[dict[str, Any]] | None] = mapped_column(JSONType)
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id", ondelete="SET NULL"))
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
