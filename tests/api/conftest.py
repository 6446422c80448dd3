"""API fixtures: an app on the migrated database whose every test rolls back, and signed-in clients.

* ``api_app``: ``create_app(...)`` with ``app.state.session_factory`` replaced by the per-test
  savepoint factory, so requests commit freely and nothing outlives the test.
* ``make_user(role, username=None)``: creates an active user; returns (username, password).
* ``client_as(role)``: a TestClient signed in as a new user of that role, carrying the session
  cookie and the ``X-CSRF-Token`` header (``.principal`` holds the user's id and username).
* ``anon``: a TestClient with no session.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.accounts.users import create_user
from gaitloop.api import create_app
from gaitloop.config import AppSettings
from tests.conftest import free_port

PASSWORD = "correct-horse-battery"
API = "/api/v1"
_counter = itertools.count(1)


@dataclass
class SignedIn:
    user_id: int
    username: str
    role: str
    csrf: str


@pytest.fixture(autouse=True)
def _fast_password_hashing(monkeypatch: pytest.MonkeyPatch) -> None:
    """Real argon2id, with the cheapest parameters: hashing dominates API test time otherwise.

    Production parameters are the library's defaults (``gaitloop.accounts.users``); hashes record
    their own parameters, so verification works either way.
    """
    from argon2 import PasswordHasher

    from gaitloop.accounts import users as accounts

    monkeypatch.setattr(
        accounts, "_hasher", PasswordHasher(time_cost=1, memory_cost=1024, parallelism=1)
    )


@pytest.fixture
def api_app(
    migrated_engine: Engine, db_session_factory: sessionmaker[Session], tmp_path: Path
) -> Iterator[FastAPI]:
    settings = AppSettings(
        database_url=migrated_engine.info_url,  # type: ignore[attr-defined]
        demo=True,
        data_dir=tmp_path / "data",
        viewer_port=free_port(),  # the worker's own, not 8081 (another worker's, or `make run`'s)
    )
    app = create_app(settings)
    app.state.engine.dispose()
    app.state.session_factory = db_session_factory
    yield app


@pytest.fixture
def make_user(db_session_factory: sessionmaker[Session]) -> Callable[..., tuple[str, int]]:
    def make(role: str, username: str | None = None, password: str = PASSWORD) -> tuple[str, int]:
        name = username or f"{role}{next(_counter)}"
        with db_session_factory() as db:
            info = create_user(db, username=name, role=role, password=password)
            db.commit()
        return name, info.id

    return make


def sign_in(app: FastAPI, username: str, password: str = PASSWORD) -> TestClient:
    """A client signed in as ``username`` with the CSRF header set."""
    client = TestClient(app, base_url="http://testserver")
    res = client.post(f"{API}/auth/login", json={"username": username, "password": password})
    assert res.status_code == 200, res.text
    body = res.json()
    assert client.cookies.get("gaitloop_csrf") == body["csrf_token"]
    client.headers["X-CSRF-Token"] = body["csrf_token"]
    client.principal = SignedIn(  # type: ignore[attr-defined]
        body["user"]["id"], username, body["user"]["role"], body["csrf_token"]
    )
    return client


@pytest.fixture
def client_as(api_app: FastAPI, make_user: Callable[..., tuple[str, int]]) -> Callable[[str], TestClient]:
    def make(role: str) -> TestClient:
        username, _ = make_user(role)
        return sign_in(api_app, username)

    return make


@pytest.fixture
def anon(api_app: FastAPI) -> TestClient:
    return TestClient(api_app, base_url="http://testserver")


IPG = {"hip_rom": 41.0, "hip_offset": 3.0, "knee_rom": 59.0, "knee_offset": 2.0,
       "speed": 2.0, "orthosis_speed": 0.6, "bws": 25.0}


def new_subject(client: TestClient, **fields: object) -> dict:
    """Create a subject (defaults: 175 cm, 70 kg, 40 y, IPG above) and return its JSON."""
    body = {"code": f"S-{next(_counter):03d}", "height_cm": 175, "weight_kg": 70,
            "age_years": 40, "sex": "female", "physiological_settings": IPG, **fields}
    res = client.post(f"{API}/subjects", json=body)
    assert res.status_code == 201, res.text
    return res.json()


def new_session(client: TestClient, subject_id: int, **fields: object) -> dict:
    res = client.post(f"{API}/sessions",
                      json={"subject_id": subject_id, "kind": "data_collection", **fields})
    assert res.status_code == 201, res.text
    return res.json()
