"""People and credentials: users with one role, sign-in sessions, device service tokens."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    Boolean,
    CheckConstraint,
    Connection,
    ForeignKey,
    Integer,
    String,
    event,
    func,
    select,
)
from sqlalchemy.orm import Mapped, Mapper, mapped_column

from gaitloop.db.base import Base, UTCDateTime, utcnow


class User(Base):
    """A person who signs in. ``role`` is one of therapist, clinician, researcher, admin."""

    __tablename__ = "users"
    __table_args__ = (
        CheckConstraint("role IN ('therapist', 'clinician', 'researcher', 'admin')", name="role"),
    )

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)
    display_name: Mapped[str] = mapped_column(String(128), default="")
    role: Mapped[str] = mapped_column(String(16))
    password_hash: Mapped[str] = mapped_column(String(255))
    active: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    person_number: Mapped[int | None] = mapped_column(
        Integer, index=True, unique=True, doc="stable pseudonymous code P01 = 1, assigned at creation")

    @property
    def person_code(self) -> str:
        """The pseudonymous code exports and reports use for this person (``P01``)."""
        return person_code(self.person_number) if self.person_number else f"U{self.id}"


def person_code(number: int) -> str:
    """``P01`` for 1, ``P123`` for 123."""
    return f"P{number:02d}"


_PENDING = "gaitloop_person_numbers_pending"


@event.listens_for(User, "before_insert")
def _assign_person_number(_mapper: Mapper[User], connection: Connection, user: User) -> None:
    # Once, at creation, the next free number; it never changes, so exports made before and
    # after someone new takes part give everyone the same code. Users inserted in one flush
    # (one INSERT for several rows) are numbered before any of them is in the table.
    if user.person_number is None:
        pending: set[int] = connection.info.setdefault(_PENDING, set())
        top = connection.execute(select(func.max(User.person_number))).scalar() or 0
        user.person_number = max(top, max(pending, default=0)) + 1
        pending.add(user.person_number)


@event.listens_for(User, "after_insert")
def _inserted(_mapper: Mapper[User], connection: Connection, user: User) -> None:
    connection.info.get(_PENDING, set()).discard(user.person_number)


class AuthSession(Base):
    """A sign-in session; the cookie carries a random token whose SHA-256 is stored here."""

    __tablename__ = "auth_sessions"

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    csrf_token: Mapped[str] = mapped_column(String(64))
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(UTCDateTime)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)


class ServiceToken(Base):
    """A bearer token for a device adapter, scoped (``ingest``) and revocable."""

    __tablename__ = "service_tokens"
    __table_args__ = (CheckConstraint("scope IN ('ingest')", name="scope"),)

    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(64), unique=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    scope: Mapped[str] = mapped_column(String(16), default="ingest")
    created_by_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
