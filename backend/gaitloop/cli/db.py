"""``gaitloop db``: schema migrations."""

from __future__ import annotations

import typer

app = typer.Typer(help="Database schema (Alembic migrations).", no_args_is_help=True)
_DB = typer.Option(None, "--database", help="database URL (default: GAITLOOP_DATABASE_URL)")


def _url(database: str | None) -> str:
    from gaitloop.config import get_settings

    return database or get_settings().database_url


@app.command()
def upgrade(revision: str = typer.Argument("head", help="Target revision."),
            database: str | None = _DB) -> None:
    """Migrate the database (--database, or GAITLOOP_DATABASE_URL) up to a revision."""
    from gaitloop.db import migrate

    url = _url(database)
    migrate.upgrade(url, revision)
    typer.echo(f"database at revision {migrate.current_revision(url)}")


@app.command()
def downgrade(revision: str = typer.Argument(..., help="Target revision, or 'base'."),
              database: str | None = _DB) -> None:
    """Migrate the database (--database, or GAITLOOP_DATABASE_URL) down to a revision."""
    from gaitloop.db import migrate

    url = _url(database)
    migrate.downgrade(url, revision)
    typer.echo(f"database at revision {migrate.current_revision(url)}")


@app.command()
def current(database: str | None = _DB) -> None:
    """Print the database's current revision."""
    from gaitloop.db import migrate

    typer.echo(migrate.current_revision(_url(database)) or "(empty)")
