"""Who is calling: the request principal and the role dependencies every router uses.

Two ways in:

* **Cookie session** (people): ``gaitloop_session`` (HttpOnly, SameSite=Strict) holds a random
  token whose SHA-256 is in ``auth_sessions``. Every POST/PATCH/PUT/DELETE made with the cookie
  must carry the session's CSRF token in ``X-CSRF-Token`` (double submit: login also sets the
  readable ``gaitloop_csrf`` cookie); otherwise 403.
* **Bearer token** (devices): ``Authorization: Bearer <token>`` checked against
  ``service_tokens``; scope ``ingest``. No CSRF check (a browser never sends it by itself).
  When an Authorization header is present it is the only credential looked at.

Usage in a router::

    from gaitloop.accounts.dependencies import Principal, require_roles, require_device

    @router.post("/things")
    def create(p: Principal = Depends(require_roles("therapist", "clinician"))): ...

    @router.get("/things")                       # researchers read everything
    def read(p: Principal = Depends(require_roles("therapist", read=True))): ...

    @router.post("/devices/{trial_id}/samples")  # device tokens only
    def ingest(p: Principal = Depends(require_device())): ...
"""

from __future__ import annotations

import hmac
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Literal

from fastapi import Depends, Request
from sqlalchemy.orm import Session

from gaitloop.accounts import sign_in as auth_service
from gaitloop.db.models import ROLES
from gaitloop.errors import DomainError
from gaitloop.web.deps import get_db, identity_session

__all__ = [
    "CSRF_COOKIE",
    "CSRF_HEADER",
    "READ_ROLE",
    "SESSION_COOKIE",
    "Principal",
    "current_principal",
    "require_device",
    "require_roles",
]

SESSION_COOKIE = "gaitloop_session"
CSRF_COOKIE = "gaitloop_csrf"
CSRF_HEADER = "X-CSRF-Token"
READ_ROLE = "researcher"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
DEVICE_ROLE = "device"


@dataclass(frozen=True)
class Principal:
    """The authenticated caller.

    Attributes:
        user_id: the user's id (None for a device).
        username: the user's name, or the service token's name for a device.
        role: therapist | clinician | researcher | admin, or ``device``.
        kind: ``user`` (cookie session) or ``device`` (bearer token).
        token_id: the ``auth_sessions`` id for a user, the ``service_tokens`` id for a device.
    """

    user_id: int | None
    username: str
    role: str
    kind: Literal["user", "device"]
    token_id: int | None

    @property
    def is_device(self) -> bool:
        return self.kind == "device"


def _unauthenticated(message: str = "sign in first") -> DomainError:
    return DomainError("unauthenticated", message, status=401)


def _bearer(request: Request, db: Session) -> Principal:
    header = request.headers.get("authorization", "")
    scheme, _, token = header.partition(" ")
    if scheme.lower() != "bearer" or not token.strip():
        raise _unauthenticated("Authorization header must be 'Bearer <token>'")
    row = auth_service.device_token(db, token.strip())
    if row is None:
        raise _unauthenticated("unknown or revoked service token")
    return Principal(None, row.name, DEVICE_ROLE, "device", row.id)


def _cookie(request: Request, db: Session) -> Principal:
    token = request.cookies.get(SESSION_COOKIE)
    if not token:
        raise _unauthenticated()
    found = auth_service.session_user(db, token)
    if found is None:
        raise _unauthenticated("session expired or signed out; sign in again")
    auth, user = found
    if request.method not in SAFE_METHODS:
        sent = request.headers.get(CSRF_HEADER, "")
        if not sent or not hmac.compare_digest(sent.encode(), auth.csrf_token.encode()):
            raise DomainError("csrf", f"missing or wrong {CSRF_HEADER} header", CSRF_HEADER,
                              status=403)
    return Principal(user.id, user.username, user.role, "user", auth.id)


def current_principal(request: Request, db: Session = Depends(get_db, scope="function")) -> Principal:
    """The caller (user by cookie or device by bearer token); 401 if neither is valid.

    Raises 403 for a cookie-authenticated mutation without the right ``X-CSRF-Token``.
    """
    cached = getattr(request.state, "principal", None)
    if isinstance(cached, Principal):
        return cached
    with identity_session(request, db) as lookup:  # the request's first query
        if "authorization" in request.headers:
            principal = _bearer(request, lookup)
        else:
            principal = _cookie(request, lookup)
    request.state.principal = principal
    return principal


def require_roles(*roles: str, read: bool = False) -> Callable[..., Awaitable[Principal]]:
    """A dependency admitting callers whose role is in ``roles``.

    Args:
        roles: user roles (therapist, clinician, researcher, admin); ``"device"`` also admits
            device tokens (devices are otherwise refused everywhere except ``require_device``).
        read: a read route: researchers are admitted as well (they read everything), but only
            for GET/HEAD requests.

    Returns:
        A FastAPI dependency yielding the :class:`Principal` (401 without a valid session,
        403 for a role not admitted).
    """
    unknown = [r for r in roles if r not in ROLES and r != DEVICE_ROLE]
    if unknown:
        raise ValueError(f"unknown role(s) {unknown}")
    allowed = frozenset(roles)

    # async: a pure check, so it runs on the loop instead of costing a worker-thread hop
    async def dependency(request: Request,
                         principal: Principal = Depends(current_principal)) -> Principal:
        if principal.role in allowed:
            return principal
        if read and principal.role == READ_ROLE and request.method in SAFE_METHODS:
            return principal
        admitted = sorted(allowed | ({READ_ROLE} if read else set()))
        raise DomainError(
            "forbidden",
            f"role {principal.role!r} may not do this; needs one of: {', '.join(admitted)}",
            status=403)

    dependency.__name__ = f"require_{'_'.join(sorted(allowed)) or 'nobody'}"
    return dependency


def require_device(*user_roles: str) -> Callable[..., Awaitable[Principal]]:
    """A dependency admitting device tokens (scope ``ingest``).

    By default only devices are admitted. Pass user roles (e.g. ``require_device("admin")``) to
    also admit those users with a cookie session — for exercising an ingest route by hand; their
    mutations are CSRF-checked like any other.
    """
    return require_roles(DEVICE_ROLE, *user_roles)
