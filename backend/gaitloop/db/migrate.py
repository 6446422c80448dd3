"""Run Alembic migrations programmatically (used by the CLI and tests)."""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config

from gaitloop.db.engine import make_engine
from gaitloop.db.queue_schema import apply_schema

__all__ = ["alembic_config", "check", "current_revision", "downgrade", "upgrade"]

_ROOT = Path(__file__).resolve().parents[3]


def alembic_config(url: str) -> Config:
    """An Alembic config for the repository's migrations against ``url``."""
    ini = _ROOT / "alembic.ini"
    if not ini.exists():
        raise FileNotFoundError(f"alembic.ini not found at {ini}; run from a source checkout")
    cfg = Config(str(ini))
    cfg.set_main_option("script_location", str(_ROOT / "migrations"))
    cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return cfg


def upgrade(url: str, revision: str = "head") -> None:
    """Migrate to ``revision``; on PostgreSQL also create the job queue's tables (procrastinate
    manages its own schema; it is needed as soon as any process defers a job to it)."""
    command.upgrade(alembic_config(url), revision)
    if url.startswith("postgresql") and revision == "head":
        apply_schema(url)


def downgrade(url: str, revision: str = "base") -> None:
    command.downgrade(alembic_config(url), revision)


def check(url: str) -> None:
    """Raise if the models and the migrations disagree (``alembic check``)."""
    command.check(alembic_config(url))


def current_revision(url: str) -> str | None:
    from alembic.runtime.migration import MigrationContext


    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            return MigrationContext.configure(conn).get_current_revision()
    finally:
        engine.dispose()


def head_revision() -> str:
    """The revision the migrations lead to (what ``upgrade`` migrates to by default)."""
    from alembic.script import ScriptDirectory

    head = ScriptDirectory.from_config(alembic_config("sqlite://")).get_current_head()
    assert head is not None, "the migrations have no head"
    return head
