"""User accounts: password hashing (argon2id) and user creation/listing."""

from __future__ import annotations

import re
from dataclasses import dataclass

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.db.models import ROLES, AuditEntry, User
from gaitloop.errors import DomainError

__all__ = [
    "MIN_PASSWORD_LENGTH",
    "AccountError",
    "UserInfo",
    "check_password",
    "create_user",
    "hash_password",
    "list_users",
    "verify_password",
]

MIN_PASSWORD_LENGTH = 10
_USERNAME = re.compile(r"^[a-z0-9][a-z0-9._-]{1,63}$")
_hasher = PasswordHasher()  # argon2id with the library's current recommended parameters

#: a username this long or longer may not appear inside the password (shorter ones only may not
#: be the whole password: "jo" inside "mojo-horse-battery" says nothing about its strength)
_USERNAME_IN_PASSWORD = 4
#: the words of the most-used passwords; each also refused with digits or symbols around it
#: ("password12", "Welcome2024!", "admin123456")
_COMMON_WORDS = frozenset(["password", "passw0rd", "p@ssw0rd", "pass", "qwerty", "qwertz", "azerty", "asdf", "asdfgh", "asdfghjkl", "zxcvbnm", "welcome", "letmein", "admin", "administrator", "root", "user", "login", "iloveyou", "monkey", "dragon", "football", "baseball", "soccer", "master", "shadow", "sunshine", "princess", "trustno1", "changeme", "secret", "default", "abc", "abcdef", "abcdefg", "abcdefghij", "test", "testing", "guest", "hello", "freedom", "whatever", "starwars", "superman", "batman", "computer", "internet", "summer", "winter", "spring", "autumn", "gaitloop", "therapist", "clinician", "researcher", "hospital", "clinic", "lokomat"])
#: keyboard and alphabet runs: a password that is a piece of one of these (either way) is refused
_RUNS = ("0123456789" * 4, "abcdefghijklmnopqrstuvwxyz" * 2, "qwertyuiopasdfghjklzxcvbnm" * 2,
         "1q2w3e4r5t6y7u8i9o0p" * 2)
_AROUND = re.compile(r"^[\W\d_]*(.*?)[\W\d_]*$")


def check_password(password: str, username: str) -> None:
    """Refuse a weak password (AccountError, field ``password``): shorter than
    :data:`MIN_PASSWORD_LENGTH`; the username, or containing it (usernames of 4 or more
    characters); at most two distinct characters (``aaaaaaaaaa``, ``abababab12``); a keyboard or
    alphabet run (``1234567890``, ``qwertyuiop``); or a very common password word with only
    digits or symbols around it (``password12``, ``Welcome2024!``)."""
    if len(password) < MIN_PASSWORD_LENGTH:
        raise AccountError("invalid",
                           f"password must have at least {MIN_PASSWORD_LENGTH} characters",
                           "password")
    low, name = password.lower(), username.strip().lower()
    if name and (low == name or (len(name) >= _USERNAME_IN_PASSWORD and name in low)):
        raise AccountError("invalid", "password must not contain the username", "password")
    core = _AROUND.match(low).group(1)  # type: ignore[union-attr]  # the pattern always matches
    if (len(set(low)) <= 2 or core in _COMMON_WORDS
            or any(low in run or low[::-1] in run for run in _RUNS)):
        raise AccountError("invalid",
                           "password is too common or too simple: choose a longer phrase of "
                           "unrelated words", "password")


class AccountError(DomainError):
    """A refused account change: ``conflict`` (409) with the current state, or an ``invalid``
    value (422)."""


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
            "invalid",
            "username must be 2–64 characters: lower-case letters, digits, '.', '_' or '-'",
            "username")
    if role not in ROLES:
        raise AccountError("invalid", f"role must be one of {', '.join(ROLES)}", "role")
    check_password(password, username)
    if session.scalar(select(User.id).where(User.username == username)) is not None:
        raise AccountError("conflict", f"user {username!r} exists already", "username", status=409)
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
