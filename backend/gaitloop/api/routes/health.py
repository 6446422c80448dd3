"""Liveness and database reachability."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from sqlalchemy import text

from gaitloop import __version__
from gaitloop.api.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, tags=["health"])


@router.get("/health", summary="Service and database status")
def health(request: Request) -> JSONResponse:
    """``{"status": "ok", "database": "ok", "version"}``; 503 with the reason if the DB fails."""
    try:
        with request.app.state.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
    except Exception as exc:  # noqa: BLE001 — any driver error means unreachable
        reason = type(exc).__name__ + ": " + str(exc).splitlines()[0][:200]
        return JSONResponse(
            {
                "status": "degraded",
                "database": "unreachable",
                "reason": reason,
                "version": __version__,
                "error": {"code": "unavailable", "message": "database unreachable", "field": None},
            },
            status_code=503,
        )
    return JSONResponse({"status": "ok", "database": "ok", "version": __version__})
