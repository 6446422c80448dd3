"""Sign in, sign out and who am I (``/auth``)."""

from __future__ import annotations

import ipaddress
from collections.abc import Sequence
from functools import lru_cache

from fastapi import APIRouter, Depends, Request, Response
from fastapi.responses import JSONResponse
from sqlalchemy.orm import Session

from gaitloop.accounts import sign_in as auth_service
from gaitloop.accounts.dependencies import CSRF_COOKIE, SESSION_COOKIE, Principal, current_principal
from gaitloop.accounts.sign_in_schemas import LoginIn, LoginOut, MeOut
from gaitloop.web.deps import get_db
from gaitloop.web.errors import error_body
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, prefix="/auth", tags=["auth"])


@lru_cache(maxsize=8)
def _networks(trusted: tuple[str, ...]) -> tuple[ipaddress.IPv4Network | ipaddress.IPv6Network, ...]:
    return tuple(ipaddress.ip_network(item, strict=False) for item in trusted)


def _is_trusted(host: str, networks: Sequence[ipaddress.IPv4Network | ipaddress.IPv6Network]) -> bool:
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        return False
    return any(address in net for net in networks)


def client_address(request: Request, trusted_proxies: Sequence[str]) -> str:
    """The address the login limit counts: the connection's peer, unless that peer is one of
    ``trusted_proxies`` (``GAITLOOP_TRUSTED_PROXIES``); then the nearest address in
    ``X-Forwarded-For`` that is not itself a trusted proxy (read right to left, since each proxy
    appends what it saw). With no trusted proxies (the default) the header is never believed, so a
    client cannot pick a fresh address for every guess.
    """
    peer = request.client.host if request.client else "unknown"
    networks = _networks(tuple(trusted_proxies))
    if not networks or not _is_trusted(peer, networks):
        return peer
    hops = [hop.strip() for value in request.headers.getlist("x-forwarded-for")
            for hop in value.split(",")]
    for hop in reversed(hops):
        if not hop:
            continue
        if not _is_trusted(hop, networks):
            return hop
    return peer  # no header, or every hop is a proxy of ours


@router.post(
    "/login",
    response_model=LoginOut,
    summary="Sign in: sets the session and CSRF cookies",
    responses={401: {"description": "wrong username or password"},
               429: {"description": "rate limited (with Retry-After)"}},
)
def login(body: LoginIn, request: Request, db: Session = Depends(get_db, scope="function")) -> Response:
    """Check the password (argon2) and open a session of ``session_hours``.

    Failures are counted per username and per client address; over the limit → 429 with
    ``Retry-After``. Login is exempt from CSRF (there is no session yet).
    """
    settings = request.app.state.settings
    limits = getattr(request.app.state, "login_limits", auth_service.LoginLimits())
    client_ip = client_address(request, settings.trusted_proxies)
    result = auth_service.login(
        db, body.username, body.password, client_ip=client_ip,
        session_hours=settings.session_hours, limits=limits,
    )
    if result is None:
        # Returned, not raised: the request's unit of work commits, so the failure is counted.
        return JSONResponse(
            error_body("unauthenticated", "wrong username or password"), status_code=401
        )
    user = result.user
    out = LoginOut(
        user=MeOut(id=user.id, username=user.username, display_name=user.display_name,
                   role=user.role, kind="user"),
        csrf_token=result.csrf_token,
        expires_at=result.expires_at,
    )
    response = JSONResponse(out.model_dump(mode="json"))
    max_age = int(settings.session_hours * 3600)
    common = {"max_age": max_age, "secure": settings.cookie_secure, "samesite": "strict", "path": "/"}
    response.set_cookie(SESSION_COOKIE, result.session_token, httponly=True, **common)
    response.set_cookie(CSRF_COOKIE, result.csrf_token, httponly=False, **common)
    return response


@router.post("/logout", status_code=204, response_class=Response,
             summary="Sign out: revokes the session",
             responses={204: {"description": "signed out; both cookies are cleared"}})
def logout(
    request: Request,
    principal: Principal = Depends(current_principal),
    db: Session = Depends(get_db, scope="function"),
) -> Response:
    """Revoke the current session in the database and clear both cookies."""
    auth_service.sign_out(db, principal)
    response = Response(status_code=204)
    secure = request.app.state.settings.cookie_secure
    for name in (SESSION_COOKIE, CSRF_COOKIE):
        response.delete_cookie(name, path="/", secure=secure, samesite="strict",
                               httponly=name == SESSION_COOKIE)
    return response


@router.get("/me", response_model=MeOut, summary="The signed-in user (or device)")
def me(principal: Principal = Depends(current_principal),
       db: Session = Depends(get_db, scope="function")) -> MeOut:
    return MeOut(id=principal.user_id, username=principal.username,
                 display_name=auth_service.display_name(db, principal), role=principal.role,
                 kind=principal.kind)
