"""Shared fixtures: real databases (SQLite always, PostgreSQL when configured) and a real server.

* ``GAITLOOP_TEST_DATABASE_URL`` (e.g. ``postgresql+psycopg://postgres@127.0.0.1:5432/test``)
  adds PostgreSQL to every database-parametrised test. Each test run creates its own database
  next to the given one and drops it at the end.
* ``GAITLOOP_REQUIRE_BROWSER=1`` turns a missing Chromium into a failure (CI sets it).
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import Engine, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.config import get_settings
from gaitloop.db.engine import make_engine

PG_ENV = "GAITLOOP_TEST_DATABASE_URL"


def _backends() -> list[str]:
    return ["sqlite", "postgresql"] if os.environ.get(PG_ENV) else ["sqlite"]


@pytest.fixture(autouse=True)
def _fresh_settings() -> Iterator[None]:
    """Settings are cached per process; clear them around every test."""
    get_settings.cache_clear()
    yield
    get_settings.cache_clear()


@pytest.fixture(scope="session")
def postgres_server_url() -> Iterator[str | None]:
    """A throw-away PostgreSQL database for this test run (None without the env var)."""
    base = os.environ.get(PG_ENV)
    if not base:
        yield None
        return
    name = f"gaitloop_test_{uuid.uuid4().hex[:10]}"
    admin = make_engine(base, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    url = make_url(base).set(database=name).render_as_string(hide_password=False)
    try:
        yield url
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.fixture(params=_backends())
def blank_database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """An empty database of each backend (PostgreSQL: a fresh schema reset per test)."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'blank.db'}"
        return
    url = request.getfixturevalue("postgres_server_url")
    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(text("DROP SCHEMA public CASCADE"))
        conn.execute(text("CREATE SCHEMA public"))
    engine.dispose()
    yield url


@pytest.fixture(scope="session", params=_backends())
def migrated_engine(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Engine]:
    """An engine on a database migrated to head once per test run, per backend."""
    from gaitloop.db import migrate

    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path_factory.mktemp('db') / 'migrated.db'}"
    else:
        url = request.getfixturevalue("postgres_server_url")
        reset = make_engine(url)
        with reset.begin() as conn:
            conn.execute(text("DROP SCHEMA public CASCADE"))
            conn.execute(text("CREATE SCHEMA public"))
        reset.dispose()
    migrate.upgrade(url)
    engine = make_engine(url)
    engine.info_url = url  # type: ignore[attr-defined]
    yield engine
    engine.dispose()


@pytest.fixture
def db_session_factory(migrated_engine: Engine) -> Iterator[sessionmaker[Session]]:
    """Sessions inside one outer transaction that is rolled back after the test.

    Code under test may commit freely: its commits release SAVEPOINTs, and nothing it wrote
    outlives the test.
    """
    connection = migrated_engine.connect()
    outer = connection.begin()
    factory = sessionmaker(
        bind=connection, expire_on_commit=False, join_transaction_mode="create_savepoint"
    )
    try:
        yield factory
    finally:
        if outer.is_active:
            outer.rollback()
        connection.close()


@pytest.fixture
def db_session(db_session_factory: sessionmaker[Session]) -> Iterator[Session]:
    with db_session_factory() as session:
        yield session


# --- a real server in a subprocess ------------------------------------------------------------

DEMO_PASSWORD = "demo-password-for-tests"


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LiveServer:
    """``gaitloop serve`` on a free port against its own migrated database.

    Args:
        tmp: a directory for the SQLite file, data dir and log.
        extra_env: more environment variables for the server.
        seed_subjects: seed a demo study of that many subjects (and an active model) first.
        database_url: use this database instead of a fresh SQLite file.
        prepare: run migrations and demo account set-up before starting.
        args: extra arguments for ``gaitloop serve``.
    """

    def __init__(
        self,
        tmp: Path,
        extra_env: dict[str, str] | None = None,
        seed_subjects: int = 0,
        database_url: str | None = None,
        prepare: bool = True,
        args: list[str] | None = None,
    ) -> None:
        import subprocess
        import sys

        tmp.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.database_url = database_url or f"sqlite:///{tmp / 'live.db'}"
        self.env = {
            **os.environ,
            "GAITLOOP_DATABASE_URL": self.database_url,
            "GAITLOOP_DEMO": "1",
            "GAITLOOP_DEMO_PASSWORD": DEMO_PASSWORD,
            "GAITLOOP_DATA_DIR": str(tmp / "data"),
            "GAITLOOP_PORT": str(self.port),
            "GAITLOOP_VIEWER_PORT": str(free_port()),
            **(extra_env or {}),
        }
        exe = [sys.executable, "-m", "gaitloop"]
        steps = [["db", "upgrade"], ["demo", "setup", "--no-seed-study"]] if prepare else []
        if seed_subjects:
            steps.append(["demo", "seed", "--subjects", str(seed_subjects), "--json"])
        for step in steps:
            subprocess.run(exe + step, env=self.env, check=True, capture_output=True)
        self.log = open(tmp / f"server-{self.port}.log", "w+")  # noqa: SIM115
        self.proc = subprocess.Popen(
            exe + ["serve", *(args or [])], env=self.env, stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        self._wait()

    def _wait(self, timeout_s: float = 60.0) -> None:
        import time

        import httpx

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited early:\n{self.output()}")
            try:
                if httpx.get(self.url + "/api/v1/health", timeout=1.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise RuntimeError(f"server not ready after {timeout_s} s:\n{self.output()}")

    def output(self) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def stop(self) -> None:
        import subprocess

        self.proc.terminate()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()


@pytest.fixture(scope="module")
def live_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    server = LiveServer(tmp_path_factory.mktemp("live"))
    try:
        yield server
    finally:
        server.stop()


def signed_in(server: LiveServer, username: str, password: str = DEMO_PASSWORD):  # type: ignore[no-untyped-def]
    """An httpx client of ``server`` signed in as ``username``, carrying the CSRF header."""
    import httpx

    client = httpx.Client(base_url=server.url, timeout=30.0)
    res = client.post("/api/v1/auth/login", json={"username": username, "password": password})
    assert res.status_code == 200, res.text
    client.headers["X-CSRF-Token"] = res.json()["csrf_token"]
    return client
