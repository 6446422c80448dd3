"""The job queue's tables on PostgreSQL: procrastinate's own schema, created beside the app's
tables by :func:`gaitloop.db.migrate.upgrade` (any process may defer a job as soon as it runs)."""

from __future__ import annotations

import procrastinate.schema
import psycopg

from gaitloop.db.engine import conninfo

__all__ = ["apply_schema"]

_SCHEMA_LOCK = 0x6A71_0001  # pg_advisory_lock key: one process applies the schema at a time


def apply_schema(database_url: str) -> bool:
    """Create procrastinate's tables if they are missing; True if this call applied them.

    Safe to call from several processes at once (an advisory lock serialises them).
    """
    with psycopg.connect(conninfo(database_url), autocommit=True) as conn:
        conn.execute("SELECT pg_advisory_lock(%s)", (_SCHEMA_LOCK,))
        try:
            exists = conn.execute(
                "SELECT to_regclass('procrastinate_jobs') IS NOT NULL").fetchone()
            if exists and exists[0]:
                return False
            conn.execute(procrastinate.schema.SchemaManager.get_schema())
            return True
        finally:
            conn.execute("SELECT pg_advisory_unlock(%s)", (_SCHEMA_LOCK,))
