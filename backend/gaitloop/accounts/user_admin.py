"""User administration beyond creation: role, active flag, display name, password reset.

Deactivating a user or resetting a password revokes the user's open sessions. The last active
admin cannot be demoted or deactivated (nobody could manage accounts any more), and no admin can
demote or deactivate themselves (409: another admin must). Passwords follow
:func:`~gaitloop.accounts.users.check_password`.
"""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from gaitloop.accounts.sign_in import revoke_user_sessions
from gaitloop.accounts.users import AccountError, check_password, create_user, hash_password
from gaitloop.db.models import ROLES, User
from gaitloop.runtime.audit import Actor, record

__all__ = [
    "add_user", "get_user", "list_users", "require_user", "update_user", "user_snapshot",
]


def user_snapshot(user: User) -> dict[str, object]:
    """The audited fields of a user (never the password hash)."""
    return {"username": user.username, "role": user.role, "active": user.active,
            "display_name": user.display_name}


def get_user(db: Session, user_id: int) -> User | None:
    return db.get(User, user_id)


def require_user(db: Session, user_id: int) -> User:
    """The user ``user_id``, or AccountError 404."""
    user = db.get(User, user_id)
    if user is None:
        raise AccountError("not_found", f"user {user_id} not found", "user_id", status=404)
    return user


def list_users(db: Session) -> list[User]:
    """Every user by username."""
    return list(db.scalars(select(User).order_by(User.username)))


def add_user(db: Session, actor: Actor, *, username: str, role: str, password: str,
             display_name: str = "") -> User:
    """Create a user (audited; see :func:`~gaitloop.accounts.users.create_user`) and return
    the row; raises AccountError."""
    info = create_user(db, username=username, role=role, password=password,
                       display_name=display_name, actor=actor.username,
                       actor_id=actor.user_id)
    user = db.get(User, info.id)
    assert user is not None
    return user


def _active_admins(db: Session) -> int:
    return int(db.scalar(
        select(func.count()).select_from(User).where(User.role == "admin", User.active.is_(True))
    ) or 0)


def update_user(
    db: Session,
    user: User,
    actor: Actor,
    *,
    role: str | None = None,
    active: bool | None = None,
    display_name: str | None = None,
    password: str | None = None,
) -> User:
    """Apply the given changes (None = unchanged) and audit them; raises AccountError."""
    before = user_snapshot(user)
    if role is not None and role not in ROLES:
        raise AccountError("invalid", f"role must be one of {', '.join(ROLES)}", "role")
    loses_admin = user.role == "admin" and user.active and (
        (role is not None and role != "admin") or active is False
    )
    if loses_admin and _active_admins(db) <= 1:
        raise AccountError("invalid", "this is the last active admin; appoint another admin first",
                           "role")
    if loses_admin and actor.user_id == user.id:
        raise AccountError("conflict",
                           "an admin cannot demote or deactivate themselves; another admin "
                           "must do it", "role" if active is not False else "active", status=409)
    if password is not None:
        check_password(password, user.username)
    if role is not None:
        user.role = role
    if active is not None:
        user.active = active
    if display_name is not None:
        user.display_name = display_name.strip() or user.username
    revoked = 0
    if password is not None:
        user.password_hash = hash_password(password)
    if password is not None or active is False:
        revoked = revoke_user_sessions(db, user.id)
    after = user_snapshot(user)
    if password is not None:
        after["password"] = "reset"
    if revoked:
        after["sessions_revoked"] = revoked
    if after != before:
        record(db, actor, "user.update", "user", user.id, before=before, after=after)
    db.flush()
    return user
