"""``gaitloop serve``: run the web application with uvicorn."""

from __future__ import annotations

import typer

from gaitloop.config import AppSettings, ConfigError


def run_server(
    settings: AppSettings,
    *,
    host: str | None = None,
    port: int | None = None,
    workers: int | None = None,
    reload: bool = False,
) -> None:
    """Check the configuration, then serve until interrupted."""
    import uvicorn

    if settings.secret_key is None and not settings.demo:
        raise typer.BadParameter("set GAITLOOP_SECRET_KEY (or GAITLOOP_DEMO=1 for the demo)")
    try:
        settings.require_secret_key()
    except ConfigError as exc:
        raise typer.BadParameter(str(exc)) from None
    n_workers = workers or settings.workers
    if n_workers > 1 and settings.is_sqlite:
        raise typer.BadParameter("several workers need PostgreSQL (GAITLOOP_DATABASE_URL)")
    uvicorn.run(
        "gaitloop.api.app:app_from_env",
        factory=True,
        host=host or settings.host,
        port=port or settings.port,
        workers=n_workers,
        reload=reload,
        log_level=settings.log_level,
        server_header=False,  # no "server: uvicorn" (docs/reliability.md, Hardening)
        # forwarded headers only from the configured proxies (uvicorn trusts 127.0.0.1 itself)
        proxy_headers=bool(settings.trusted_proxies),
        forwarded_allow_ips=[str(p) for p in settings.trusted_proxies],
    )


def register(app: typer.Typer) -> None:
    @app.command()
    def serve(
        host: str = typer.Option(None, help="Bind address (default GAITLOOP_HOST, 127.0.0.1)."),
        port: int = typer.Option(None, help="Port (default GAITLOOP_PORT, 8000)."),
        workers: int = typer.Option(None, help="Worker processes (PostgreSQL only if > 1)."),
        reload: bool = typer.Option(False, help="Reload on code changes (development)."),
    ) -> None:
        """Serve the API and the browser UI."""
        from gaitloop.config import get_settings

        run_server(get_settings(), host=host, port=port, workers=workers, reload=reload)
