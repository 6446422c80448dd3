"""GET /api/v1/health against real databases."""

from __future__ import annotations

import os

import pytest
from fastapi.testclient import TestClient

from gaitloop import __version__
from gaitloop.api import create_app
from gaitloop.config import AppSettings


def test_health_ok(migrated_engine) -> None:  # type: ignore[no-untyped-def]
    app = create_app(AppSettings(database_url=migrated_engine.info_url, demo=True))
    with TestClient(app) as client:
        res = client.get("/api/v1/health")
    assert res.status_code == 200
    assert res.json() == {"status": "ok", "database": "ok", "disk": "ok", "version": __version__}


def test_health_503_when_database_unreachable(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # A port nothing listens on: the connection is refused.
    from tests.conftest import free_port

    url = f"postgresql+psycopg://postgres@127.0.0.1:{free_port()}/nothing?connect_timeout=2"
    app = create_app(AppSettings(database_url=url, demo=True))
    with TestClient(app) as client:
        res = client.get("/api/v1/health")
    assert res.status_code == 503
    body = res.json()
    assert body["database"] == "unreachable" and body["reason"]
    assert "Traceback" not in res.text


def test_unknown_api_route_is_json_error(migrated_engine) -> None:  # type: ignore[no-untyped-def]
    app = create_app(AppSettings(database_url=migrated_engine.info_url, demo=True))
    with TestClient(app) as client:
        res = client.get("/api/v1/nope")
    assert res.status_code == 404
    assert res.json()["error"]["code"] == "not_found"


def test_a_full_disk_is_reported_by_health_and_writes_say_so(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A real tmpfs that fills up: /health answers 503 naming the disk, and a write that fails
    for lack of space answers 507 with a message, not a generic 500 (issue 22, item 13)."""
    import subprocess

    from gaitloop.db import migrate
    from tests.api.conftest import API, PASSWORD

    mount = tmp_path / "tiny"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=6m", "tmpfs", str(mount)],
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:  # CI runs as root: there the test must run, not skip
        if os.environ.get("CI"):
            pytest.fail(f"cannot mount a tmpfs: {done.stderr.strip()}")
        pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.strip()}")
    try:
        url = f"sqlite:///{mount / 'gaitloop.db'}"
        migrate.upgrade(url)
        app = create_app(AppSettings(database_url=url, data_dir=mount, secret_key="k" * 40))
        from gaitloop.accounts.users import create_user

        with app.state.session_factory.begin() as db:
            create_user(db, username="clin.disk", role="clinician", password=PASSWORD)
        client = TestClient(app, base_url="http://testserver")
        token = client.post(f"{API}/auth/login", json={"username": "clin.disk",
                                                       "password": PASSWORD}).json()["csrf_token"]
        client.headers["X-CSRF-Token"] = token
        filler = mount / "filler"
        with filler.open("wb") as fh:
            try:
                while True:
                    fh.write(b"\0" * 65536)
                    fh.flush()
            except OSError:
                pass
        res = client.get("/api/v1/health")
        assert res.status_code == 503 and res.json()["disk"] == "full"
        assert str(mount) in res.json()["reason"]
        codes = set()
        for i in range(40):  # enough rows to need a new page of the database file
            r = client.post(f"{API}/subjects", json={"code": f"DISK-{i:02d}", "height_cm": 170,
                                                     "weight_kg": 70, "age_years": 40,
                                                     "sex": "unknown"})
            codes.add(r.status_code)
            if r.status_code == 507:
                assert "disk is full" in r.json()["error"]["message"]
                break
        assert 507 in codes and 500 not in codes, codes
        app.state.engine.dispose()
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)
