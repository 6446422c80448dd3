"""Liveness, database reachability and free disk space."""

from __future__ import annotations

import shutil
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from sqlalchemy import text

from gaitloop import __version__
from gaitloop.api.schemas import HealthOut
from gaitloop.db.engine import sqlite_path
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, tags=["health"])

#: Below this much free space where the app writes (its data folder, a SQLite database's folder)
#: new recordings, exports and imports would fail: /health says so (one 75-s recording stores
#: about 0.5 MiB, an export of a 16-subject study with signals about 150 MiB).
MIN_FREE_BYTES = 64 * 2**20


def _low_disk(request: Request) -> str | None:
    settings = request.app.state.settings
    folders = {Path(settings.data_dir)}
    db_file = sqlite_path(settings.database_url)
    if db_file is not None:
        folders.add(db_file.parent)
    for folder in sorted(folders):
        probe = folder if folder.exists() else folder.parent
        try:
            free = shutil.disk_usage(probe).free
        except OSError:
            continue
        if free < MIN_FREE_BYTES:
            return (f"only {free / 2**20:.1f} MiB free in {probe} (at least "
                    f"{MIN_FREE_BYTES // 2**20} MiB needed): new recordings and exports would fail")
    return None


@router.get("/health", response_model=HealthOut, response_model_exclude_unset=True,
            summary="Service and database status",
            responses={503: {"model": HealthOut,
                             "description": "degraded: the database is unreachable or the disk "
                                            "is (nearly) full"}})
def health(request: Request) -> JSONResponse:
    """``{"status": "ok", "database": "ok", "disk": "ok", "version"}``; 503 with the reason if
    the database fails or the disk where the app writes is (nearly) full."""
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
    disk = _low_disk(request)
    if disk is not None:
        return JSONResponse(
            {"status": "degraded", "database": "ok", "disk": "full", "reason": disk,
             "version": __version__,
             "error": {"code": "unavailable", "message": disk, "field": None}},
            status_code=503)
    return JSONResponse({"status": "ok", "database": "ok", "disk": "ok", "version": __version__})
