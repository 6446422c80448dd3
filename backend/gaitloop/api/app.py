"""The FastAPI application factory."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

import anyio.to_thread
from fastapi import Depends, FastAPI
from fastapi.staticfiles import StaticFiles
from starlette.types import ASGIApp

from gaitloop import __version__
from gaitloop.accounts import sign_in_endpoints, token_endpoints, user_endpoints
from gaitloop.accounts.dependencies import SESSION_COOKIE
from gaitloop.api import health_endpoints, meta_endpoints, viewer_endpoints
from gaitloop.api.security import SecurityHeaders, install_docs
from gaitloop.api.viewer_feed import start_viewer, stop_viewer
from gaitloop.config import AppSettings, get_settings
from gaitloop.db.engine import make_engine, make_session_factory
from gaitloop.exports import study_endpoints
from gaitloop.learning import endpoints as learning_endpoints
from gaitloop.runtime import events
from gaitloop.runtime.job_queue import ProcrastinateRunner
from gaitloop.runtime.jobs import LocalJobRunner
from gaitloop.runtime.pg_bus import PostgresBus
from gaitloop.study import (
    rating_endpoints,
    recording_endpoints,
    session_device_endpoints,
    session_endpoints,
    subject_endpoints,
)
from gaitloop.study.session_walker import SessionWalkers
from gaitloop.trials import device_endpoints
from gaitloop.trials import endpoints as trial_endpoints
from gaitloop.trials.engine import RESUME_EVERY_S, TrialEngine
from gaitloop.web.deps import check_request
from gaitloop.web.errors import install_error_handlers

__all__ = ["FRONTEND_DIR", "create_app"]

FRONTEND_DIR = Path(__file__).resolve().parents[3] / "frontend"
API_PREFIX = "/api/v1"
OPENAPI_URL = f"{API_PREFIX}/openapi.json"


class GaitloopAPI(FastAPI):
    """FastAPI whose whole middleware stack, the 500 handler included, sits inside
    :class:`~gaitloop.api.security.SecurityHeaders`: every response carries the headers."""

    def build_middleware_stack(self) -> ASGIApp:
        return SecurityHeaders(super().build_middleware_stack(), self.state.settings)


def create_app(settings: AppSettings | None = None) -> FastAPI:
    """Build the app. Nothing connects until the first request or the lifespan starts."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # sync routes and SSE polling share this pool; live trials keep many streams open
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.thread_pool
        start_background_services(app)
        try:
            yield
        finally:
            stop_background_services(app)
            app.state.engine.dispose()

    app = GaitloopAPI(
        title="gaitloop",
        version=__version__,
        description="Rating-based recommendations for gait-rehabilitation robot settings.",
        lifespan=lifespan,
        docs_url=None,  # install_docs: Swagger UI from local assets, no CDN
        redoc_url=None,  # ReDoc would load from a CDN
        openapi_url=OPENAPI_URL,
        dependencies=[Depends(check_request)],  # huge ids, NUL characters: 404/422, not 500
    )
    app.state.settings = settings
    app.state.bus = None
    app.state.job_runner = None
    app.state.trial_engine = None
    app.state.session_walkers = None
    app.state.engine = make_engine(settings.database_url)
    app.state.session_factory = make_session_factory(app.state.engine)
    install_error_handlers(app)
    app.include_router(health_endpoints.router, prefix=API_PREFIX)
    app.include_router(meta_endpoints.router, prefix=API_PREFIX)
    app.include_router(sign_in_endpoints.router, prefix=API_PREFIX)
    app.include_router(token_endpoints.router, prefix=API_PREFIX)
    app.include_router(user_endpoints.router, prefix=API_PREFIX)
    app.include_router(subject_endpoints.router, prefix=API_PREFIX)
    app.include_router(session_endpoints.router, prefix=API_PREFIX)
    app.include_router(rating_endpoints.router, prefix=API_PREFIX)
    app.include_router(recording_endpoints.router, prefix=API_PREFIX)
    app.include_router(learning_endpoints.router, prefix=API_PREFIX)
    app.include_router(trial_endpoints.router, prefix=API_PREFIX)
    app.include_router(device_endpoints.router, prefix=API_PREFIX)
    app.include_router(session_device_endpoints.router, prefix=API_PREFIX)
    app.include_router(viewer_endpoints.router, prefix=API_PREFIX)
    app.include_router(study_endpoints.router, prefix=API_PREFIX)
    install_docs(app, OPENAPI_URL)
    if FRONTEND_DIR.is_dir():
        app.mount("/", StaticFiles(directory=FRONTEND_DIR, html=True), name="frontend")
    return app


def start_background_services(app: FastAPI) -> None:
    """The event bus and the job runner (unless a test installed its own)."""

    settings: AppSettings = app.state.settings
    if getattr(app.state, "bus", None) is None:
        use_pg = settings.event_bus == "postgres" or (
            settings.event_bus == "auto" and not settings.is_sqlite
        )
        if use_pg:

            app.state.bus = PostgresBus(settings.database_url)
        else:
            app.state.bus = events.InProcessBus()
        app.state.owns_bus = True
    app.state.previous_bus = events.configure_bus(app.state.bus)
    if getattr(app.state, "job_runner", None) is None:
        if settings.job_queue == "procrastinate":

            app.state.job_runner = ProcrastinateRunner(settings.database_url)
        else:

            app.state.job_runner = LocalJobRunner(settings.database_url)
        app.state.owns_runner = True
    if app.state.trial_engine is None:

        app.state.trial_engine = TrialEngine(app.state.session_factory)
        # virtual trials an earlier run walked; with several processes, those of one that died
        app.state.trial_engine.start_resuming(RESUME_EVERY_S if settings.workers > 1 else None)
    if app.state.session_walkers is None:

        app.state.session_walkers = SessionWalkers(app.state.session_factory)
    if getattr(app.state, "viewer", None) is None:  # the 3D viewer (its own thread and port)

        app.state.viewer = start_viewer(settings, app.state.session_factory,
                                        session_cookie=SESSION_COOKIE)


def stop_background_services(app: FastAPI) -> None:

    if getattr(app.state, "viewer", None) is not None:

        stop_viewer(app.state.viewer)
        app.state.viewer = None
    if app.state.trial_engine is not None:
        app.state.trial_engine.close()
    if app.state.session_walkers is not None:
        app.state.session_walkers.close()
    if getattr(app.state, "owns_runner", False):
        app.state.job_runner.close()
        app.state.job_runner = None
    events.configure_bus(app.state.previous_bus)
    if getattr(app.state, "owns_bus", False):
        app.state.bus.close()
        app.state.bus = None


def app_from_env() -> FastAPI:
    """uvicorn factory entry point (``gaitloop.api.app:app_from_env``)."""
    return create_app()
