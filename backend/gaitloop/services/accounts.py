"""User accounts: password hashing (argon2id) and user creation/listing."""

from __future__ import annotations

import re
from dataclasses import dataclass

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.db.models import ROLES, AuditEntry, User

__all__ = [
    "MIN_PASSWORD_LENGTH",
    "AccountError",
    "UserInfo",
    "create_user",
    "hash_password",
    "list_users",
    "verify_password",
]

MIN_PASSWORD_LENGTH = 10
_USERNAME = re.compile(r"^[a-z0-9][a-z0-9._-]{1,63}$")
_hasher = PasswordHasher()  # argon2id with the library's current recommended parameters


class AccountError(ValueError):
    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class UserInfo:
    id: int
    username: str
    display_name: str
    role: str
    active: bool


def hash_password(password: str) -> str:
    return _hasher.hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    """True if ``password`` matches; never raises for a wrong password or a malformed hash."""
    try:
        return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def _info(user: User) -> UserInfo:
    return UserInfo(user.id, user.username, user.display_name, user.role, user.active)


def create_user(
    session: Session,
    *,
    username: str,
    role: str,
    password: str,
    display_name: str = "",
    actor: str = "system",
    actor_id: int | None = None,
) -> UserInfo:
    """Create a user; raises AccountError for a bad username, role or password, or a duplicate."""
    username = username.strip().lower()
    if not _USERNAME.match(username):
        raise AccountError(
            "username must be 2–64 characters: lower-case letters, digits, '.', '_' or '-'",
            "username",
        )
    if role not in ROLES:
        raise AccountError(f"role must be one of {', '.join(ROLES)}", "role")
    if len(password) < MIN_PASSWORD_LENGTH:
        raise AccountError(
            f"password must have at least {MIN_PASSWORD_LENGTH} characters", "password"
        )
    if session.scalar(select(User.id).where(User.username == username)) is not None:
        raise AccountError(f"user {username!r} exists already", "username")
    user = User(
        username=username,
        role=role,
        password_hash=hash_password(password),
        display_name=display_name or username,
    )
    session.add(user)
    session.flush()
    session.add(
        AuditEntry(
            user_id=actor_id,
            actor=actor,
            action="user.create",
            entity="user",
            entity_id=str(user.id),
            after={"username": username, "role": role, "display_name": user.display_name},
        )
    )
    return _info(user)


def list_users(session: Session) -> list[UserInfo]:
    return [_info(u) for u in session.scalars(select(User).order_by(User.username))]
