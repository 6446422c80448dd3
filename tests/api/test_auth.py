"""Sign-in, sessions, CSRF, login rate limiting and device tokens, on real databases."""

from __future__ import annotations

from datetime import timedelta

from fastapi.testclient import TestClient
from sqlalchemy import select, update

from gaitloop.accounts.sign_in import LoginLimits, hash_token
from gaitloop.db.base import utcnow
from gaitloop.db.models import AuditEntry, AuthSession
from tests.api.conftest import API, PASSWORD, sign_in


def test_login_sets_cookies_and_me(api_app, make_user) -> None:  # type: ignore[no-untyped-def]
    name, uid = make_user("therapist")
    client = TestClient(api_app)
    res = client.post(f"{API}/auth/login", json={"username": name, "password": PASSWORD})
    assert res.status_code == 200
    cookies = res.headers.get_list("set-cookie")
    session_cookie = next(c for c in cookies if c.startswith("gaitloop_session="))
    csrf_cookie = next(c for c in cookies if c.startswith("gaitloop_csrf="))
    assert "HttpOnly" in session_cookie and "SameSite=strict" in session_cookie
    assert "HttpOnly" not in csrf_cookie and "SameSite=strict" in csrf_cookie
    assert "Secure" not in session_cookie  # cookie_secure defaults to False
    me = client.get(f"{API}/auth/me")
    assert me.status_code == 200
    assert me.json() == {"id": uid, "username": name, "display_name": name,
                         "role": "therapist", "kind": "user"}


def test_session_token_is_stored_hashed(api_app, make_user, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    name, uid = make_user("clinician")
    client = sign_in(api_app, name)
    raw = client.cookies.get("gaitloop_session")
    with db_session_factory() as db:
        rows = list(db.scalars(select(AuthSession).where(AuthSession.user_id == uid)))
    assert len(rows) == 1 and rows[0].token_hash == hash_token(raw) and rows[0].token_hash != raw


def test_secure_cookie_flag_from_settings(api_app, make_user) -> None:  # type: ignore[no-untyped-def]
    api_app.state.settings = api_app.state.settings.model_copy(update={"cookie_secure": True})
    name, _ = make_user("therapist")
    res = TestClient(api_app).post(f"{API}/auth/login", json={"username": name, "password": PASSWORD})
    assert all("Secure" in c for c in res.headers.get_list("set-cookie"))


def test_wrong_password_and_unknown_user_are_401_alike(api_app, make_user) -> None:  # type: ignore[no-untyped-def]
    name, _ = make_user("therapist")
    client = TestClient(api_app)
    a = client.post(f"{API}/auth/login", json={"username": name, "password": "wrong-password"})
    b = client.post(f"{API}/auth/login", json={"username": "nobody", "password": "wrong-password"})
    assert a.status_code == b.status_code == 401
    assert a.json() == b.json()
    assert a.json()["error"]["code"] == "unauthenticated"


def test_me_without_session_is_401(anon) -> None:  # type: ignore[no-untyped-def]
    res = anon.get(f"{API}/auth/me")
    assert res.status_code == 401
    assert res.json()["error"]["code"] == "unauthenticated"
    anon.cookies.set("gaitloop_session", "forged")
    assert anon.get(f"{API}/auth/me").status_code == 401


def test_logout_revokes_the_session(api_app, make_user, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    name, _ = make_user("therapist")
    client = sign_in(api_app, name)
    raw = client.cookies.get("gaitloop_session")
    assert client.post(f"{API}/auth/logout").status_code == 204
    # Even a client that kept the old cookie is signed out: the row is revoked.
    stale = TestClient(api_app)
    stale.cookies.set("gaitloop_session", raw)
    assert stale.get(f"{API}/auth/me").status_code == 401
    with db_session_factory() as db:
        actions = list(db.scalars(select(AuditEntry.action).where(AuditEntry.actor == name)))
    assert "auth.login" in actions and "auth.logout" in actions


def test_logout_needs_csrf(api_app, make_user) -> None:  # type: ignore[no-untyped-def]
    name, _ = make_user("therapist")
    client = sign_in(api_app, name)
    del client.headers["X-CSRF-Token"]
    res = client.post(f"{API}/auth/logout")
    assert res.status_code == 403 and res.json()["error"]["code"] == "csrf"
    res = client.post(f"{API}/auth/logout", headers={"X-CSRF-Token": "wrong"})
    assert res.status_code == 403
    assert client.get(f"{API}/auth/me").status_code == 200  # still signed in


def test_expired_session_is_401(api_app, make_user, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    name, uid = make_user("therapist")
    client = sign_in(api_app, name)
    with db_session_factory() as db:
        db.execute(update(AuthSession).where(AuthSession.user_id == uid)
                   .values(expires_at=utcnow() - timedelta(seconds=1)))
        db.commit()
    res = client.get(f"{API}/auth/me")
    assert res.status_code == 401 and "expired" in res.json()["error"]["message"]


def test_login_rate_limited_per_username(api_app, make_user) -> None:  # type: ignore[no-untyped-def]
    api_app.state.login_limits = LoginLimits(per_username=3, per_client=100, window_s=300)
    name, _ = make_user("therapist")
    client = TestClient(api_app)
    for _ in range(3):
        r = client.post(f"{API}/auth/login", json={"username": name, "password": "bad-password"})
        assert r.status_code == 401
    r = client.post(f"{API}/auth/login", json={"username": name, "password": PASSWORD})
    assert r.status_code == 429
    assert r.json()["error"]["code"] == "rate_limited"
    assert 1 <= int(r.headers["Retry-After"]) <= 301
    # Other usernames from the same client are not affected by this username's failures.
    other, _ = make_user("therapist")
    assert client.post(f"{API}/auth/login", json={"username": other, "password": PASSWORD}).status_code == 200


def test_login_rate_limited_per_client(api_app, make_user) -> None:  # type: ignore[no-untyped-def]
    api_app.state.login_limits = LoginLimits(per_username=100, per_client=4, window_s=300)
    client = TestClient(api_app)
    for i in range(4):
        r = client.post(f"{API}/auth/login", json={"username": f"guess{i}", "password": "x"})
        assert r.status_code == 401
    name, _ = make_user("admin")
    r = client.post(f"{API}/auth/login", json={"username": name, "password": PASSWORD})
    assert r.status_code == 429 and "client" in r.json()["error"]["message"]


def test_successful_login_resets_the_username_count(api_app, make_user) -> None:  # type: ignore[no-untyped-def]
    api_app.state.login_limits = LoginLimits(per_username=2, per_client=100, window_s=300)
    name, _ = make_user("therapist")
    client = TestClient(api_app)
    client.post(f"{API}/auth/login", json={"username": name, "password": "bad-password"})
    assert client.post(f"{API}/auth/login", json={"username": name, "password": PASSWORD}).status_code == 200
    client.post(f"{API}/auth/login", json={"username": name, "password": "bad-password"})
    assert client.post(f"{API}/auth/login", json={"username": name, "password": PASSWORD}).status_code == 200


def test_inactive_user_cannot_sign_in(api_app, client_as, make_user) -> None:  # type: ignore[no-untyped-def]
    name, uid = make_user("therapist")
    admin = client_as("admin")
    assert admin.patch(f"{API}/users/{uid}", json={"active": False}).status_code == 200
    r = TestClient(api_app).post(f"{API}/auth/login", json={"username": name, "password": PASSWORD})
    assert r.status_code == 401


# --- device service tokens -------------------------------------------------------------------


def test_service_token_lifecycle(api_app, client_as, db_session_factory) -> None:  # type: ignore[no-untyped-def]
    admin = client_as("admin")
    res = admin.post(f"{API}/service-tokens", json={"name": "lokomat-1"})
    assert res.status_code == 201
    token = res.json()["token"]
    assert token.startswith("glt_")
    listed = admin.get(f"{API}/service-tokens").json()
    assert [t["name"] for t in listed] == ["lokomat-1"] and "token" not in listed[0]
    device = TestClient(api_app, headers={"Authorization": f"Bearer {token}"})
    me = device.get(f"{API}/auth/me").json()
    assert me == {"id": None, "username": "lokomat-1", "display_name": "lokomat-1",
                  "role": "device", "kind": "device"}
    assert admin.post(f"{API}/service-tokens", json={"name": "lokomat-1"}).status_code == 409
    assert admin.delete(f"{API}/service-tokens/{res.json()['id']}").status_code == 200
    assert device.get(f"{API}/auth/me").status_code == 401
    with db_session_factory() as db:
        actions = {a for a in db.scalars(select(AuditEntry.action))}
    assert {"service_token.create", "service_token.revoke"} <= actions


def test_service_tokens_are_admin_only(client_as, anon) -> None:  # type: ignore[no-untyped-def]
    assert anon.get(f"{API}/service-tokens").status_code == 401
    for role in ("therapist", "clinician", "researcher"):
        c = client_as(role)
        assert c.get(f"{API}/service-tokens").status_code == 403
        assert c.post(f"{API}/service-tokens", json={"name": "x-device"}).status_code == 403


def test_device_token_scope_is_ingest_only(api_app, client_as) -> None:  # type: ignore[no-untyped-def]
    admin = client_as("admin")
    token = admin.post(f"{API}/service-tokens", json={"name": "rig"}).json()["token"]
    device = TestClient(api_app, headers={"Authorization": f"Bearer {token}"})
    for path in ("/users", "/subjects", "/sessions", "/service-tokens"):
        assert device.get(API + path).status_code == 403, path
    assert device.post(f"{API}/subjects", json={}).status_code == 403
    bad = TestClient(api_app, headers={"Authorization": "Bearer nope"})
    assert bad.get(f"{API}/auth/me").status_code == 401
    basic = TestClient(api_app, headers={"Authorization": "Basic abc"})
    assert basic.get(f"{API}/auth/me").status_code == 401
