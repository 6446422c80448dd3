"""One error shape for every failure: ``{"error": {"code", "message", "field"}}``.

Every refusal a service or a dependency raises is a :class:`gaitloop.errors.DomainError`; one
handler turns it into that answer with its status (and headers). Framework errors (unknown
route, body validation) and database conflicts get the same shape here. No stack trace reaches
a client; unexpected errors are logged server-side with a reference id.
"""

from __future__ import annotations

import logging
import uuid

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import IntegrityError, OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException

from gaitloop.errors import DomainError

log = logging.getLogger("gaitloop.api")

__all__ = ["error_body", "install_error_handlers"]


def error_body(code: str, message: str, field: str | None = None) -> dict:
    return {"error": {"code": code, "message": message, "field": field}}


_STATUS_CODES = {
    400: "bad_request",
    401: "unauthenticated",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "too_large",
    415: "unsupported_media_type",
    422: "invalid",
    429: "rate_limited",
    503: "unavailable",
}


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(DomainError)
    async def _domain_error(_req: Request, exc: DomainError) -> JSONResponse:
        return JSONResponse(error_body(exc.code, exc.message, exc.field), status_code=exc.status,
                            headers=dict(exc.headers) if exc.headers else None)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(_req: Request, exc: StarletteHTTPException) -> JSONResponse:
        code = _STATUS_CODES.get(exc.status_code, "error")
        message = exc.detail if isinstance(exc.detail, str) else code.replace("_", " ")
        return JSONResponse(
            error_body(code, message), status_code=exc.status_code, headers=exc.headers
        )

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_req: Request, exc: RequestValidationError) -> JSONResponse:
        errors = exc.errors()
        first = errors[0] if errors else {}
        loc = [str(p) for p in first.get("loc", ()) if p not in ("body", "query", "path")]
        field = ".".join(loc) or None
        message = first.get("msg", "invalid request")
        if field:
            message = f"{field}: {message}"
        return JSONResponse(error_body("invalid", message, field), status_code=422)

    @app.exception_handler(RecursionError)
    async def _too_deep(req: Request, exc: RecursionError) -> JSONResponse:
        # json.loads of a body nested ~1000 levels deep, in a route that parses its own body
        # (recording uploads, study imports); FastAPI's own body parsing answers 400 already
        if "decoding a JSON" in str(exc):
            return JSONResponse(error_body("bad_request", "the JSON document is nested too "
                                           "deeply; nothing was changed"), status_code=400)
        return await _unexpected(req, exc)

    @app.exception_handler(IntegrityError)
    async def _conflict(_req: Request, exc: IntegrityError) -> JSONResponse:
        # A uniqueness or foreign-key rule the service's own check could not see: a concurrent
        # request wrote first (PostgreSQL runs such requests truly in parallel).
        log.info("integrity conflict: %s", exc.orig)
        return JSONResponse(error_body(
            "conflict", "another request changed the same data at the same moment; nothing was "
            "changed: reload and try again"), status_code=409)

    @app.exception_handler(OperationalError)
    async def _operational(req: Request, exc: OperationalError) -> JSONResponse:
        text = str(exc.orig).lower()
        if "disk is full" in text or "no space left" in text:
            log.error("disk full: %s", exc.orig)
            return JSONResponse(error_body(
                "insufficient_storage", "the server's disk is full; nothing was saved: tell "
                "the administrator"), status_code=507)
        return await _unexpected(req, exc)

    @app.exception_handler(Exception)
    async def _unexpected(_req: Request, exc: Exception) -> JSONResponse:
        ref = uuid.uuid4().hex[:12]
        log.exception("unhandled error (ref %s)", ref, exc_info=exc)
        return JSONResponse(
            error_body("internal", f"internal error (reference {ref}); nothing was changed"),
            status_code=500,
        )
