"""Shared fixtures: real databases (SQLite always, PostgreSQL when configured) and a real server.

* ``GAITLOOP_TEST_DATABASE_URL`` (e.g. ``postgresql+psycopg://postgres@127.0.0.1:5432/test``)
  adds PostgreSQL to every database-parametrised test. Each test process (each pytest-xdist
  worker) creates its own database next to the given one, named after the run and the worker
  (``gaitloop_t<run>_gw0``), and drops it at the end; the controlling process drops whatever of
  the run is left.
* ``GAITLOOP_REQUIRE_BROWSER=1`` turns a missing Chromium into a failure (CI sets it).
* Servers listen on ports of the worker's own range (:func:`free_port`).
* The demo study is seeded once per run (:class:`DemoDatabases`) and copied for every server
  that needs it: a SQLite file copy, or ``CREATE DATABASE ... TEMPLATE`` on PostgreSQL.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import random
import socket
import sqlite3
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from sqlalchemy import Engine, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.config import get_settings
from gaitloop.db.engine import make_engine

PG_ENV = "GAITLOOP_TEST_DATABASE_URL"
DEMO_PASSWORD = "demo-password-for-tests"
DEMO_SUBJECTS = 2  # the seeded demo study every seeded server starts from


def backends() -> list[str]:
    return ["sqlite", "postgresql"] if os.environ.get(PG_ENV) else ["sqlite"]


_backends = backends


# --- one test run, several workers ------------------------------------------------------------

_RUN: dict[str, str] = {}


def pytest_configure(config: pytest.Config) -> None:
    """The run's id, shared by the controller and its pytest-xdist workers (database names)."""
    workerinput = getattr(config, "workerinput", None)
    if workerinput is not None:
        uid = workerinput["testrunuid"]
    else:
        uid = getattr(config.option, "testrunuid", None) or uuid.uuid4().hex
        if hasattr(config.option, "testrunuid"):
            config.option.testrunuid = uid  # pytest-xdist hands this one to its workers
    _RUN["uid"] = uid[:10]


def pytest_sessionfinish(session: pytest.Session) -> None:
    """In the controlling process: drop every PostgreSQL database this run left behind."""
    if getattr(session.config, "workerinput", None) is not None or not os.environ.get(PG_ENV):
        return
    _drop_databases(f"{pg_prefix()}%")


def worker_id() -> str:
    """``gw0``, ``gw1``, ... under pytest-xdist; ``main`` otherwise."""
    return os.environ.get("PYTEST_XDIST_WORKER", "main")


def _worker_index() -> int:
    wid = worker_id()
    return int(wid[2:]) if wid.startswith("gw") and wid[2:].isdigit() else 0


def pg_prefix() -> str:
    return f"gaitloop_t{_RUN.get('uid', 'x')}"


def _admin_engine() -> Engine:
    return make_engine(os.environ[PG_ENV], isolation_level="AUTOCOMMIT")


def _pg_url(name: str) -> str:
    return make_url(os.environ[PG_ENV]).set(database=name).render_as_string(hide_password=False)


def _drop_databases(like: str) -> None:
    admin = _admin_engine()
    try:
        with admin.connect() as conn:
            names = conn.execute(text("SELECT datname FROM pg_database WHERE datname LIKE :p"),
                                 {"p": like}).scalars().all()
            for name in names:
                conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    finally:
        admin.dispose()


# Ports: each worker draws from a range of its own (1000 ports from 20000 + 1000 × index, below
# Linux's ephemeral range), at random within it so concurrent runs rarely meet, never handing out
# one port twice and only ports that can be bound right now.
PORT_BASE, PORTS_PER_WORKER = 20000, 1000
_handed_out: set[int] = set()


def free_port() -> int:
    lo = PORT_BASE + PORTS_PER_WORKER * (_worker_index() % 12)
    for _ in range(2000):
        port = random.randrange(lo, lo + PORTS_PER_WORKER)
        if port in _handed_out:
            continue
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        _handed_out.add(port)
        return port
    raise RuntimeError(f"no free port in {lo}..{lo + PORTS_PER_WORKER - 1}")


# Slow tests (`make test-fast` leaves them out): closed-loop studies and trials, seeded simulated
# studies, real servers and processes. Node-id prefixes, kept here in one list rather than as
# marks spread over modules; a test may also say @pytest.mark.slow itself. So are the tests that
# use the simulator tests' trained forward model (tests/sim/conftest.py's ``trained``).
SLOW = (
    "tests/e2e/",
    "tests/scale/",
    "tests/research/test_export_roundtrip.py",
    "tests/sim/test_evaluate.py",
    "tests/sim/test_oracle_jump.py::test_closed_loop_reaches_with_fewer_adaptations",
    "tests/sim/test_pairing.py::test_trials_output_keeps_a_record_per_trial_and_strategy",
    "tests/sim/test_protocol_multi_deviation.py",
    "tests/sim/test_runner_lokomat.py",
    "tests/sim/test_study.py",
    "tests/sim/test_therapist.py::test_two_raters_agree_as_published",
    "tests/sim/test_trials.py",
    "tests/unit/test_reward_ipm.py::test_merging_on_a_simulated_study",
    "tests/api/test_export_coding.py::test_demo_sessions_and_walks_start_before_they_end",
    "tests/api/test_exports.py",  # a simulated study with trials per test (tests/research/builders)
    "tests/api/test_study.py",  # the same
    "tests/api/test_job_worker_faults.py",
    "tests/api/test_login_client_address.py::test_served_image_limits",
    "tests/api/test_login_xff_live.py",
    "tests/api/test_study_import_toy_plant.py",
    "tests/api/test_table7_sim_parity.py",
    "tests/api/test_health.py::test_health_503_when_database_unreachable",  # a 10 s connect wait
    "tests/test_deploy_files.py",  # docker-compose processes, ~2 s each
    "tests/unit/test_dataset_builders.py::test_core_dataset_does_not_import_pandas",  # a process
    "tests/unit/test_library_doc.py::test_the_walkthrough_runs",  # the library page's study
)
SLOW_FIXTURES = {"trained"}


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist reads the groups
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Marks :data:`SLOW`; groups for ``--dist loadgroup``: a test module runs on one worker (its
    module-scoped servers and simulated studies are made once), and so do all browser tests (one
    seeded server and one Chromium, in the order they were written in)."""
    for item in items:
        if item.nodeid.startswith(SLOW) or SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
        if item.get_closest_marker("xdist_group") is None:
            group = "browser" if item.get_closest_marker("browser") else item.nodeid.split("::")[0]
            item.add_marker(pytest.mark.xdist_group(group))


# --- fixtures ---------------------------------------------------------------------------------


@pytest.fixture(autouse=True)
def _fresh_settings() -> Iterator[None]:
    """Settings are cached per process; clear them around every test."""
    get_settings.cache_clear()
    yield
    get_settings.cache_clear()


@pytest.fixture(scope="session")
def postgres_server_url() -> Iterator[str | None]:
    """This worker's throw-away PostgreSQL database (None without the env var)."""
    if not os.environ.get(PG_ENV):
        yield None
        return
    name = f"{pg_prefix()}_{worker_id()}"
    admin = _admin_engine()
    with admin.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    try:
        yield _pg_url(name)
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.fixture
def postgres_only_url(postgres_server_url: str | None) -> str:
    """This worker's PostgreSQL database, for a test that exists only there (advisory locks,
    procrastinate). Without GAITLOOP_TEST_DATABASE_URL it is skipped on a developer's machine and
    fails in CI (``CI`` or ``GAITLOOP_REQUIRE_POSTGRES=1``): there it must run."""
    if postgres_server_url is None:
        message = f"needs PostgreSQL: set {PG_ENV}"
        if os.environ.get("CI") or os.environ.get("GAITLOOP_REQUIRE_POSTGRES") == "1":
            pytest.fail(message)
        pytest.skip(message)
    return postgres_server_url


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


# --- the demo study, seeded once per run ------------------------------------------------------


def run_cli(args: list[str], env: dict[str, str] | None = None, input: str | None = None):  # type: ignore[no-untyped-def]
    """``gaitloop <args>`` in this process through typer's CliRunner, with ``env`` set on top of
    the environment while it runs (settings are re-read before and after). Returns click's
    ``Result`` (``exit_code``, ``stdout``, ``stderr``); an exception the CLI did not turn into an
    exit code is raised, as a real process would print its traceback."""
    from typer.testing import CliRunner

    from gaitloop.cli import app

    get_settings.cache_clear()
    try:
        return CliRunner().invoke(app, [str(a) for a in args], env=env, input=input,
                                  catch_exceptions=False)
    finally:
        get_settings.cache_clear()


def prepare_database(url: str, subjects: int, data_dir: Path,
                     extra_env: dict[str, str] | None = None) -> None:
    """What a deployment runs before serving, in this process: ``db upgrade``, ``demo setup``
    (accounts with :data:`DEMO_PASSWORD`) and, with ``subjects``, ``demo seed``."""
    env = {"GAITLOOP_DATABASE_URL": url, "GAITLOOP_DEMO": "1",
           "GAITLOOP_DEMO_PASSWORD": DEMO_PASSWORD, "GAITLOOP_DATA_DIR": str(data_dir),
           **(extra_env or {})}
    steps = [["db", "upgrade"], ["demo", "setup", "--no-seed-study"]]
    if subjects:
        steps.append(["demo", "seed", "--subjects", str(subjects), "--json"])
    for step in steps:
        res = run_cli(step, env)
        if res.exit_code != 0:
            raise RuntimeError(f"gaitloop {' '.join(step)} exited {res.exit_code}:\n"
                               f"{res.stdout}{res.stderr}")


def _sqlite_copy(src: Path, dst: Path) -> None:
    """A consistent copy of a SQLite database (WAL included) through the backup API."""
    source, target = sqlite3.connect(src), sqlite3.connect(dst)
    try:
        source.backup(target)
    finally:
        target.close()
        source.close()


class DemoDatabases:
    """Demo databases made once per run and copied for each use.

    ``url(backend, subjects, dest)`` is a new database of ``backend``: migrated, with the demo
    accounts and, with ``subjects``, that many seeded demo subjects and an active model. Each
    kind is prepared once per run, under a file lock in a directory the pytest-xdist workers
    share; then SQLite copies the template file into ``dest`` and PostgreSQL clones the template
    database (``CREATE DATABASE <run>_<worker>_c<n> TEMPLATE <run>_demo<subjects>``).
    """

    def __init__(self, shared: Path) -> None:
        self.shared = shared
        self._clones = itertools.count(1)

    @contextmanager
    def _lock(self) -> Iterator[None]:
        self.shared.mkdir(parents=True, exist_ok=True)
        with open(self.shared / "lock", "w") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def _template(self, backend: str, subjects: int) -> str:
        with self._lock():
            if backend == "sqlite":
                path = self.shared / f"demo{subjects}.db"
                if not path.exists():
                    work = self.shared / f"demo{subjects}-{worker_id()}"
                    work.mkdir(exist_ok=True)
                    prepare_database(f"sqlite:///{work / 'seed.db'}", subjects, work / "data")
                    _sqlite_copy(work / "seed.db", work / "done.db")
                    (work / "done.db").rename(path)
                return str(path)
            name = f"{pg_prefix()}_demo{subjects}"
            done = self.shared / f"{name}.done"
            if not done.exists():
                admin = _admin_engine()
                try:
                    with admin.connect() as conn:
                        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
                        conn.execute(text(f'CREATE DATABASE "{name}"'))
                finally:
                    admin.dispose()
                prepare_database(_pg_url(name), subjects, self.shared / f"{name}-data")
                done.touch()
            return name

    def url(self, backend: str, subjects: int, dest: Path) -> str:
        template = self._template(backend, subjects)
        if backend == "sqlite":
            dest.mkdir(parents=True, exist_ok=True)
            target = dest / "live.db"
            _sqlite_copy(Path(template), target)
            return f"sqlite:///{target}"
        name = f"{pg_prefix()}_{worker_id()}_c{next(self._clones)}"
        admin = _admin_engine()
        try:
            with admin.connect() as conn:
                conn.execute(text(f'CREATE DATABASE "{name}" TEMPLATE "{template}"'))
        finally:
            admin.dispose()
        return _pg_url(name)  # dropped with the run's other databases


_DEMO: list[DemoDatabases] = []


@pytest.fixture(scope="session", autouse=True)
def demo_databases(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DemoDatabases]:
    """The run's :class:`DemoDatabases` (nothing is seeded until a test asks)."""
    base = tmp_path_factory.getbasetemp()
    demo = DemoDatabases((base.parent if worker_id() != "main" else base) / "demo-templates")
    _DEMO.append(demo)
    try:
        yield demo
    finally:
        _DEMO.remove(demo)


# --- a real server in a subprocess ------------------------------------------------------------


class LiveServer:
    """``gaitloop serve`` on a free port of this worker against its own database.

    Args:
        tmp: a directory for the SQLite file, data dir and log.
        extra_env: more environment variables for the server.
        seed_subjects: start from the demo study seeded with that many subjects (and an active
            model); 0 for the demo accounts only.
        database_url: use this database instead of a copy of the run's demo database.
        prepare: without ``database_url``, start from a copy of the demo database (accounts,
            ``seed_subjects``); with it, migrate and set up (and seed) that database in this
            process first. ``prepare=False`` serves ``database_url`` as it is.
        args: extra arguments for ``gaitloop serve``.
        backend: the demo database's backend, ``sqlite`` or ``postgresql``.
    """

    def __init__(
        self,
        tmp: Path,
        extra_env: dict[str, str] | None = None,
        seed_subjects: int = 0,
        database_url: str | None = None,
        prepare: bool = True,
        args: list[str] | None = None,
        backend: str = "sqlite",
    ) -> None:
        import subprocess
        import sys

        tmp.mkdir(parents=True, exist_ok=True)
        if database_url is None and prepare:
            demo = _DEMO[-1] if _DEMO else DemoDatabases(tmp / "demo-templates")
            database_url = demo.url(backend, seed_subjects, tmp)
        elif database_url is not None and prepare:
            prepare_database(database_url, seed_subjects, tmp / "data", extra_env)
        self.database_url = database_url or f"sqlite:///{tmp / 'live.db'}"
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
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
        self.log = open(tmp / f"server-{self.port}.log", "w+")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "gaitloop", "serve", *(args or [])], env=self.env,
            stdout=self.log, stderr=subprocess.STDOUT,
        )
        try:
            self._wait()
        except BaseException:
            self.stop()  # a server that never got ready must not outlive the run
            raise

    def _wait(self, timeout_s: float = 180.0) -> None:
        """Until /health answers 200 (a start on a loaded machine can take a minute)."""
        import time

        import httpx

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited early:\n{self.output()}")
            try:
                if httpx.get(self.url + "/api/v1/health", timeout=5.0).status_code == 200:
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
