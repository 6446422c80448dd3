"""``gaitloop worker``: run background jobs from the PostgreSQL queue (procrastinate)."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    @app.command()
    def worker(
        once: bool = typer.Option(False, "--once", help="Exit when the queue is empty."),
        concurrency: int = typer.Option(1, min=1, max=8, help="Jobs at a time in this process."),
        name: str = typer.Option("", help="Worker name in logs (default: host-pid)."),
    ) -> None:
        """Take jobs (training, evaluation) from the queue; run as many as you like, anywhere.

        Needs GAITLOOP_DATABASE_URL on PostgreSQL; the app must run with
        GAITLOOP_JOB_QUEUE=procrastinate so that it defers jobs here. Every minute one of the
        workers also settles the jobs of workers that stopped sending heartbeats (failed if they
        were running, retried if not yet started) and defers queued jobs the queue lost.
        """
        import logging
        import os
        import socket

        from gaitloop.config import get_settings
        from gaitloop.runtime.job_queue import QUEUE, apply_schema, make_app

        settings = get_settings()
        if settings.is_sqlite:
            raise typer.BadParameter("the job worker needs PostgreSQL (GAITLOOP_DATABASE_URL)")
        logging.basicConfig(level=settings.log_level.upper(),
                            format="%(asctime)s %(levelname)s %(name)s: %(message)s")
        if apply_schema(settings.database_url):
            typer.echo("created the job queue's tables")
        app = make_app(settings.database_url)
        worker_name = name or f"{socket.gethostname()}-{os.getpid()}"
        typer.echo(f"worker {worker_name} taking jobs from queue {QUEUE}")
        app.run_worker(queues=[QUEUE], wait=not once, concurrency=concurrency, name=worker_name,
                       fetch_job_polling_interval=2.0)
