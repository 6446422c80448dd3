"""Which app process walks a virtual trial's device: a lease per trial.

A virtual Lokomat is a thread inside one app process. When that process stops, the trial keeps
running in the database with nobody walking it; another process (or the same one, restarted)
takes the lease and walks it again. On PostgreSQL, where several app processes run, the lease is
a session-level advisory lock on one connection of the holding process: PostgreSQL releases it
the moment that connection ends, however the process ended (``kill -9`` included), so no lease
outlives its holder and no clean-up is needed. SQLite runs one app process, so its leases are
kept in memory.
"""

from __future__ import annotations

import logging
import threading

import psycopg

from gaitloop.db.engine import conninfo

__all__ = ["LEASE_CLASS", "DeviceLeases"]

log = logging.getLogger("gaitloop.trials")

#: first key of ``pg_try_advisory_lock(int, int)``; the trial id is the second
LEASE_CLASS = 0x6A72


class DeviceLeases:
    """Claim and release the lease of walking a trial's virtual device."""

    def __init__(self, database_url: str) -> None:
        self._dsn = conninfo(database_url) if database_url.startswith("postgresql") else None
        self._held: set[int] = set()
        self._conn: psycopg.Connection | None = None
        self._lock = threading.Lock()

    def claim(self, trial_id: int) -> bool:
        """True if this process now holds the trial's lease (also if it held it already)."""
        with self._lock:
            if trial_id in self._held:  # PostgreSQL counts a lock taken twice: take it once
                return True
            if self._dsn is None:
                self._held.add(trial_id)
                return True
            try:
                got = self._connection().execute("SELECT pg_try_advisory_lock(%s, %s)",
                                                 (LEASE_CLASS, trial_id)).fetchone()
            except psycopg.Error:
                log.exception("could not claim the device lease of trial %s", trial_id)
                self._drop_connection()
                return False
            if got and got[0]:
                self._held.add(trial_id)
                return True
            return False

    def release(self, trial_id: int) -> None:
        with self._lock:
            if trial_id not in self._held:
                return
            self._held.discard(trial_id)
            if self._dsn is None or self._conn is None:
                return
            try:
                self._conn.execute("SELECT pg_advisory_unlock(%s, %s)", (LEASE_CLASS, trial_id))
            except psycopg.Error:
                self._drop_connection()  # the lock went with the connection

    def held(self) -> set[int]:
        with self._lock:
            return set(self._held)

    def lost(self) -> set[int]:
        """Leases this process believes it holds but whose connection ended (PostgreSQL was
        restarted): another process may walk those trials now."""
        with self._lock:
            if self._dsn is None or not self._held:
                return set()
            try:
                if self._conn is not None and not self._conn.closed:
                    self._conn.execute("SELECT 1")
                    return set()
            except psycopg.Error:
                pass
            self._drop_connection()
            gone, self._held = self._held, set()
            return gone

    def close(self) -> None:
        with self._lock:
            self._held.clear()
            self._drop_connection()

    def _connection(self) -> psycopg.Connection:
        if self._conn is None or self._conn.closed:
            assert self._dsn is not None
            self._conn = psycopg.connect(self._dsn, autocommit=True, connect_timeout=5)
        return self._conn

    def _drop_connection(self) -> None:
        if self._conn is not None:
            try:
                self._conn.close()
            except psycopg.Error:
                pass
        self._conn = None
