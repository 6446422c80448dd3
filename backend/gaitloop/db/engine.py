"""Engine and session factory. Nothing connects until a factory is called."""

from __future__ import annotations

import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Connection, Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

__all__ = [
    "READ_ONLY_OPTION",
    "URGENT_OPTION",
    "conninfo",
    "make_engine",
    "make_session_factory",
    "mark_read_only",
    "mark_urgent",
    "read_only",
    "sqlite_path",
]

READ_ONLY_OPTION = "gaitloop_read_only"
URGENT_OPTION = "gaitloop_urgent_write"


def sqlite_path(url: str) -> Path | None:
    """The database file of a SQLite URL (None for in-memory or other databases)."""
    u = make_url(url)
    if u.get_backend_name() != "sqlite" or not u.database or u.database == ":memory:":
        return None
    return Path(u.database)


def make_engine(url: str, **kwargs: object) -> Engine:
    """Create an engine for ``url``.

    SQLite gets WAL journaling, enforced foreign keys, a busy timeout, and an explicit
    ``BEGIN IMMEDIATE`` so that SAVEPOINTs and transaction boundaries behave as on PostgreSQL
    (SQLAlchemy's documented recipe for pysqlite). IMMEDIATE takes the write lock up front: a
    deferred transaction that reads and then writes fails at once with "database is locked" when
    another connection committed in between (its snapshot is stale, waiting cannot help), whereas
    IMMEDIATE transactions queue on the busy timeout. Sessions opened with :func:`read_only`
    (or marked with :func:`mark_read_only`) begin DEFERRED with ``PRAGMA query_only`` instead: in
    WAL mode they neither wait for nor block writers, and a write in them is an error.
    """
    u = make_url(url)
    if u.get_backend_name() == "sqlite":
        path = sqlite_path(url)
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
        connect_args = {"check_same_thread": False, "timeout": 30}
        if path is not None:
            # enough kept open for every request thread (40) and the engine's: connections
            # beyond the pool were closed at checkin and reopened (with their PRAGMAs) on the
            # next burst of device chunks, twice a second under 50 live trials
            kwargs.setdefault("pool_size", 50)
            kwargs.setdefault("max_overflow", 20)
        engine = create_engine(u, connect_args=connect_args, **kwargs)

        @event.listens_for(engine, "connect")
        def _on_connect(dbapi_conn: Any, _record: Any) -> None:
            dbapi_conn.isolation_level = None  # let SQLAlchemy emit BEGIN itself
            cur = dbapi_conn.cursor()
            if path is not None:
                cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute("PRAGMA busy_timeout=30000")
            cur.close()

        writers = _WriterQueue()

        @event.listens_for(engine, "begin")
        def _on_begin(conn: Connection) -> None:
            options = conn.get_execution_options()
            ro = bool(options.get(READ_ONLY_OPTION))
            if conn.info.get(READ_ONLY_OPTION, False) != ro:  # per pooled connection
                conn.exec_driver_sql(f"PRAGMA query_only={int(ro)}")  # a write fails loudly
                conn.info[READ_ONLY_OPTION] = ro
            if not ro:
                writers.enter(conn.info, urgent=bool(options.get(URGENT_OPTION)))
            try:
                conn.exec_driver_sql(f"BEGIN {'DEFERRED' if ro else 'IMMEDIATE'}")
            except BaseException:
                writers.leave(conn.info)
                raise

        @event.listens_for(engine, "commit")
        @event.listens_for(engine, "rollback")
        def _on_end(conn: Connection) -> None:
            # just before the DBAPI commit/rollback: a waiter may meet SQLite's lock for the
            # moment the commit takes (a 1 ms sleep), but after-commit hooks that write (e.g.
            # starting a virtual device) never wait on their own transaction's turn
            writers.leave(conn.info)

        @event.listens_for(engine, "checkin")
        def _on_checkin(_dbapi_conn: Any, record: Any) -> None:
            writers.leave(record.info)  # the transaction has ended (committed or rolled back)

        @event.listens_for(engine, "invalidate")
        def _on_invalidate(_dbapi_conn: Any, record: Any, _exc: BaseException | None) -> None:
            writers.leave(record.info)

        return engine
    kwargs.setdefault("pool_pre_ping", True)
    # live trials keep many requests in flight (device chunks, SSE replays, the engine's
    # transactions); SQLAlchemy's default of 5 + 10 made them queue for a connection
    kwargs.setdefault("pool_size", 10)
    kwargs.setdefault("max_overflow", 20)
    return create_engine(u, **kwargs)


class _WriterQueue:
    """Writers of one process take turns on a mutex before ``BEGIN IMMEDIATE``.

    Without it they would meet at SQLite's lock, whose busy handler polls with sleeps of up to
    100 ms: under many concurrent writers a waiter can oversleep every release and the tail
    latency grows to seconds. On the mutex a waiter is woken the moment the writer before it
    gives its connection back. (Writers in other processes still meet at SQLite's lock.)
    The mutex is held from BEGIN to the COMMIT/ROLLBACK (or until the connection returns to the
    pool or is invalidated, whichever comes first); it is not tied to a thread, since a request's
    transaction is committed on the event loop, not the thread that began it.

    Urgent writers (sessions marked with :func:`mark_urgent`: the trial engine's short
    recommendation write) take the next turn before the others waiting; a request's write
    transaction spans its thread hops, so under 50 live trials dozens of them queue at once
    and a recommendation behind all of them waited seconds.
    """

    KEY = "gaitloop_writer"

    def __init__(self, timeout_s: float = 30.0) -> None:
        self._lock = threading.Lock()
        self._turn = (threading.Condition(self._lock), threading.Condition(self._lock))
        self._waiting = [0, 0]  # urgent, other
        self._held = False
        self._timeout_s = timeout_s

    def enter(self, info: dict[Any, Any], urgent: bool = False) -> None:
        if info.get(self.KEY):
            return  # this connection already holds it (a second transaction before checkin)
        level = 0 if urgent else 1
        deadline = time.monotonic() + self._timeout_s
        with self._lock:
            self._waiting[level] += 1
            try:
                while self._held or (level == 1 and self._waiting[0]):
                    left = deadline - time.monotonic()
                    if left <= 0 or not self._turn[level].wait(left):
                        if not self._held:
                            self._wake_next()  # pass on a turn this waiter was given
                        raise sqlite3.OperationalError(
                            "database is locked (writer queue timeout)")
                self._held = True
            finally:
                self._waiting[level] -= 1
        info[self.KEY] = True

    def leave(self, info: dict[Any, Any]) -> None:
        if info.pop(self.KEY, False):
            with self._lock:
                self._held = False
                self._wake_next()

    def _wake_next(self) -> None:
        """Wake one waiter, urgent ones first (call with the lock held)."""
        if self._waiting[0]:
            self._turn[0].notify()
        elif self._waiting[1]:
            self._turn[1].notify()


def make_session_factory(engine: Engine) -> sessionmaker[Session]:
    """Sessions that keep loaded attributes after commit (objects are handed to the API layer)."""
    return sessionmaker(engine, expire_on_commit=False)


def mark_read_only(session: Session) -> Session:
    """Make ``session``'s next transaction a read.

    SQLite: ``BEGIN DEFERRED`` with ``PRAGMA query_only`` (no write lock; a write fails).
    PostgreSQL: autocommit — under READ COMMITTED every statement has its own snapshot anyway,
    so a read loses nothing and saves the BEGIN and COMMIT round trips (writes are not refused
    there: the SQLite tests catch a read route that writes). A session bound to a connection
    already in a transaction (the tests' savepoint sessions) is left as it is.
    Must be called before the session's first statement.
    """
    options: dict[str, object] = {READ_ONLY_OPTION: True}
    bind = session.get_bind()
    if isinstance(bind, Engine) and bind.dialect.name == "postgresql":
        options["isolation_level"] = "AUTOCOMMIT"
    session.connection(execution_options=options)
    return session


def mark_urgent(session: Session) -> Session:
    """Make ``session``'s next transaction an urgent write: on SQLite it takes the next turn in
    the process's writer queue before the writers already waiting (keep such transactions
    short: the trial engine's recommendation write). Elsewhere it changes nothing.
    Must be called before the session's first statement."""
    bind = session.get_bind()
    if isinstance(bind, Engine) and bind.dialect.name == "sqlite":
        session.connection(execution_options={URGENT_OPTION: True})
    return session


@contextmanager
def read_only(factory: sessionmaker[Session]) -> Iterator[Session]:
    """A session for reading only (it must not write: on SQLite a write could fail at once)."""
    with factory() as session:
        yield mark_read_only(session)


def conninfo(sqlalchemy_url: str) -> str:
    """A libpq URI for psycopg from a SQLAlchemy ``postgresql+psycopg://`` URL."""
    return make_url(sqlalchemy_url).set(drivername="postgresql").render_as_string(
        hide_password=False
    )
