"""Sign-in sessions, login rate limiting and device service tokens.

Tokens are random (``secrets.token_urlsafe``); only their SHA-256 is stored, so a copy of the
database does not let anyone sign in. The CSRF token of a session is stored as given: it is not a
credential on its own (it is useless without the HttpOnly session cookie).

Failed logins are counted in the ``login_attempts`` table, so every app worker (and every
machine) sees the same count: per username (since its last successful login) and per client
address, within a sliding window.
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Protocol

from sqlalchemy import bindparam, delete, func, select
from sqlalchemy.orm import Session

from gaitloop.accounts.users import hash_password, verify_password
from gaitloop.db.base import utcnow
from gaitloop.db.models import AuthSession, LoginAttempt, ServiceToken, User
from gaitloop.errors import DomainError
from gaitloop.runtime.audit import Actor, record

__all__ = [
    "AuthError",
    "LoginLimits",
    "LoginResult",
    "RateLimited",
    "aware",
    "create_service_token",
    "device_token",
    "display_name",
    "hash_token",
    "list_service_tokens",
    "login",
    "logout",
    "revoke_service_token",
    "revoke_user_sessions",
    "session_user",
    "sign_out",
]

# argon2 hash of a random password: verified against when the username is unknown, so that a
# wrong username costs as much time as a wrong password (no user enumeration by timing).
_DUMMY_HASH = hash_password(secrets.token_urlsafe(16))


class AuthError(DomainError):
    """A token operation that cannot be done (unknown, duplicate or revoked)."""


@dataclass(frozen=True)
class LoginLimits:
    """Failed-login limits: at most ``per_username`` failures for one username and
    ``per_client`` failures from one client address within ``window_s`` seconds."""

    per_username: int = 5
    per_client: int = 20
    window_s: float = 300.0


class RateLimited(DomainError):
    """Too many failed logins (429); retry after ``retry_after_s`` seconds (``Retry-After``)."""

    def __init__(self, retry_after_s: int, scope: str) -> None:
        super().__init__("rate_limited", f"too many failed sign-ins for this {scope}; try again "
                         f"in {retry_after_s} s", status=429,
                         headers={"Retry-After": str(retry_after_s)})
        self.retry_after_s = retry_after_s
        self.scope = scope


@dataclass(frozen=True)
class LoginResult:
    """A successful login: the cookie values (the raw session token is never stored)."""

    user: User
    session_token: str
    csrf_token: str
    expires_at: datetime


def aware(moment: datetime) -> datetime:
    """A UTC-aware datetime (SQLite returns stored UTC times without a zone)."""
    return moment if moment.tzinfo is not None else moment.replace(tzinfo=UTC)


def hash_token(token: str) -> str:
    """SHA-256 hex digest of a token (what the database stores)."""
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def _retry_after(db: Session, where: object, since: datetime, limit: int, window: float) -> int:
    """Seconds until the oldest counted failure leaves the window, or 0 when under the limit."""
    failures = (
        select(LoginAttempt.at)
        .where(where, LoginAttempt.success.is_(False), LoginAttempt.at > since)  # type: ignore[arg-type]
        .order_by(LoginAttempt.at.desc())
        .limit(limit)
    )
    times = list(db.scalars(failures))
    if len(times) < limit:
        return 0
    oldest = aware(times[-1])
    return max(1, int((oldest + timedelta(seconds=window) - utcnow()).total_seconds()) + 1)


def _check_rate(db: Session, username: str, client_ip: str, limits: LoginLimits) -> None:
    now = utcnow()
    window_start = now - timedelta(seconds=limits.window_s)
    db.execute(delete(LoginAttempt).where(LoginAttempt.at <= window_start))
    last_ok = db.scalar(
        select(func.max(LoginAttempt.at)).where(
            LoginAttempt.username == username, LoginAttempt.success.is_(True)
        )
    )
    since_user = max(window_start, aware(last_ok)) if last_ok is not None else window_start
    wait = _retry_after(
        db, LoginAttempt.username == username, since_user, limits.per_username, limits.window_s
    )
    if wait:
        raise RateLimited(wait, "username")
    wait = _retry_after(
        db, LoginAttempt.client_ip == client_ip, window_start, limits.per_client, limits.window_s
    )
    if wait:
        raise RateLimited(wait, "client")


def login(
    db: Session,
    username: str,
    password: str,
    *,
    client_ip: str,
    session_hours: float,
    limits: LoginLimits = LoginLimits(),
) -> LoginResult | None:
    """Check a username and password and open a session.

    Returns None for a wrong username/password or an inactive account (the caller answers 401
    and commits, so the failure is counted). Raises :class:`RateLimited` before checking the
    password when the limits are reached (that attempt is not counted).
    """
    username = username.strip().lower()[:64]
    client_ip = client_ip[:64]
    _check_rate(db, username, client_ip, limits)
    user = db.scalar(select(User).where(User.username == username))
    ok = verify_password(user.password_hash if user else _DUMMY_HASH, password)
    ok = ok and user is not None and user.active
    db.add(LoginAttempt(username=username, client_ip=client_ip, success=ok))
    if not ok or user is None:
        record(db, "anonymous", "auth.login_failed", "user", user.id if user else None,
               after={"username": username, "client_ip": client_ip})
        return None
    token = secrets.token_urlsafe(32)
    csrf = secrets.token_urlsafe(32)
    expires = utcnow() + timedelta(hours=session_hours)
    row = AuthSession(
        token_hash=hash_token(token), csrf_token=csrf, user_id=user.id, expires_at=expires
    )
    db.add(row)
    db.flush()
    record(db, user.username, "auth.login", "auth_session", row.id,
           after={"user_id": user.id, "client_ip": client_ip, "expires_at": expires})
    return LoginResult(user=user, session_token=token, csrf_token=csrf, expires_at=expires)


# Built once: this runs on every cookie-authenticated request.
_SESSION_USER = (
    select(AuthSession, User)
    .join(User, User.id == AuthSession.user_id)
    .where(AuthSession.token_hash == bindparam("token_hash"))
)


def session_user(db: Session, token: str) -> tuple[AuthSession, User] | None:
    """The open session and its active user for a raw session token, or None."""
    row = db.execute(_SESSION_USER, {"token_hash": hash_token(token)}).first()
    if row is None:
        return None
    auth, user = row[0], row[1]
    if auth.revoked_at is not None or aware(auth.expires_at) <= utcnow() or not user.active:
        return None
    return auth, user


def logout(db: Session, auth: AuthSession, actor: Actor) -> None:
    """Revoke one session (the cookie stops working at once, also in other workers)."""
    if auth.revoked_at is None:
        auth.revoked_at = utcnow()
        record(db, actor, "auth.logout", "auth_session", auth.id,
               before={"revoked_at": None}, after={"revoked_at": auth.revoked_at})


class Caller(Actor, Protocol):
    """A signed-in caller (the API's ``Principal``): a user's session or a device's token."""

    @property
    def token_id(self) -> int | None: ...

    @property
    def is_device(self) -> bool: ...


def sign_out(db: Session, caller: Caller) -> None:
    """Revoke the caller's own session: AuthError 400 for a device (it has none), 401 when the
    session was deleted since the caller was looked up."""
    if caller.is_device or caller.token_id is None:
        raise AuthError("bad_request", "devices have no session to sign out of", status=400)
    auth = db.get(AuthSession, caller.token_id)
    if auth is None:  # deleted between the lookup and now: nothing left to revoke
        raise AuthError("unauthenticated", "session expired or signed out; sign in again",
                        status=401)
    logout(db, auth, caller)


def display_name(db: Session, caller: Caller) -> str:
    """The caller's display name: the user's, or the device token's name."""
    if caller.user_id is not None:
        user = db.get(User, caller.user_id)
        if user is not None:
            return user.display_name
    return caller.username


def revoke_user_sessions(db: Session, user_id: int) -> int:
    """Revoke every open session of a user (deactivation, password reset); returns how many."""
    now = utcnow()
    rows = list(
        db.scalars(
            select(AuthSession).where(
                AuthSession.user_id == user_id, AuthSession.revoked_at.is_(None)
            )
        )
    )
    for row in rows:
        row.revoked_at = now
    return len(rows)


def device_token(db: Session, token: str) -> ServiceToken | None:
    """The unrevoked service token for a raw bearer token, or None."""
    row = db.scalar(select(ServiceToken).where(ServiceToken.token_hash == hash_token(token)))
    if row is None or row.revoked_at is not None:
        return None
    return row


def create_service_token(
    db: Session, name: str, actor: Actor, scope: str = "ingest"
) -> tuple[ServiceToken, str]:
    """Create a device token; returns the row and the raw token (shown once, never stored)."""
    if scope != "ingest":
        raise AuthError("invalid", "scope must be 'ingest'", "scope")
    if db.scalar(select(ServiceToken.id).where(ServiceToken.name == name)) is not None:
        raise AuthError("conflict", f"a service token named {name!r} exists already", "name",
                        status=409)
    raw = "glt_" + secrets.token_urlsafe(32)
    row = ServiceToken(
        name=name, token_hash=hash_token(raw), scope=scope, created_by_id=actor.user_id
    )
    db.add(row)
    db.flush()
    record(db, actor, "service_token.create", "service_token", row.id,
           after={"name": name, "scope": scope})
    return row, raw


def revoke_service_token(db: Session, token_id: int, actor: Actor) -> ServiceToken:
    """Revoke a device token (idempotent); raises AuthError(404) if unknown."""
    row = db.get(ServiceToken, token_id)
    if row is None:
        raise AuthError("not_found", f"service token {token_id} not found", "token_id", status=404)
    if row.revoked_at is None:
        row.revoked_at = utcnow()
        record(db, actor, "service_token.revoke", "service_token", row.id,
               before={"revoked_at": None}, after={"revoked_at": row.revoked_at})
    return row


def list_service_tokens(db: Session) -> list[ServiceToken]:
    """Every service token, newest first (hashes are never shown)."""
    return list(db.scalars(select(ServiceToken).order_by(ServiceToken.id.desc())))
