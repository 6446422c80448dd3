"""Races that PostgreSQL runs truly in parallel answer 409, like SQLite's serialised writes do,
not 500 (issue 22, item 10): eight clinicians registering the same subject code at once."""

from __future__ import annotations

import threading

from fastapi.testclient import TestClient

from gaitloop.accounts.users import create_user
from gaitloop.api.app import create_app
from gaitloop.config import AppSettings
from gaitloop.db import migrate
from tests.api.conftest import API, PASSWORD


def test_the_same_subject_code_at_once_is_one_201_and_409s(blank_database_url: str) -> None:
    migrate.upgrade(blank_database_url)
    app = create_app(AppSettings(database_url=blank_database_url, secret_key="k" * 40))
    with app.state.session_factory.begin() as db:
        for i in range(8):
            create_user(db, username=f"clin.race{i}", role="clinician", password=PASSWORD)
    clients = []
    for i in range(8):
        c = TestClient(app, base_url="http://testserver")
        token = c.post(f"{API}/auth/login", json={"username": f"clin.race{i}",
                                                  "password": PASSWORD}).json()["csrf_token"]
        c.headers["X-CSRF-Token"] = token
        clients.append(c)
    barrier, statuses = threading.Barrier(8), []

    def register(c: TestClient) -> None:
        barrier.wait()
        res = c.post(f"{API}/subjects", json={"code": "RACE-01", "height_cm": 170,
                                              "weight_kg": 70, "age_years": 40})
        statuses.append((res.status_code, res.json().get("error", {}).get("code")))

    threads = [threading.Thread(target=register, args=(c,)) for c in clients]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    codes = sorted(s for s, _ in statuses)
    assert codes == [201] + [409] * 7, statuses
    assert {e for s, e in statuses if s == 409} == {"conflict"}
    app.state.engine.dispose()
