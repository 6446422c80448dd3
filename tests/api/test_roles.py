"""The role matrix of docs/api.md: 401 without a session, 403 for a role not admitted, 403 for
a cookie mutation without the CSRF header; admitted roles get past authorisation."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from tests.api.conftest import API, IPG, new_session, new_subject
from tests.api.test_study import DeferredRunner

ROLES = ("therapist", "clinician", "researcher", "admin", "device")
T, C, R, A, D = ROLES

# (method, path, body, roles admitted)
MATRIX: list[tuple[str, str, dict | None, set[str]]] = [
    ("GET", "/users", None, {A}),
    ("POST", "/users", {"username": "new.user", "role": "therapist", "password": "x" * 12}, {A}),
    ("PATCH", "/users/{user}", {"display_name": "Renamed"}, {A}),
    ("GET", "/service-tokens", None, {A}),
    ("POST", "/service-tokens", {"name": "rig-{n}"}, {A}),
    ("GET", "/subjects", None, {T, C, R}),
    ("POST", "/subjects", {"code": "S-9{n}", "height_cm": 170, "weight_kg": 60, "age_years": 30},
     {T, C}),
    ("GET", "/subjects/{subject}", None, {T, C, R}),
    ("PATCH", "/subjects/{subject}", {"age_years": 41}, {T, C}),
    ("GET", "/sessions", None, {T, C, R}),
    ("POST", "/sessions", {"subject_id": "{subject}", "kind": "closed_loop"}, {T, C}),
    ("GET", "/sessions/{session}", None, {T, C, R}),
    ("PATCH", "/sessions/{session}", {"hardware_notes": "ok"}, {T, C}),
    ("POST", "/sessions/{session}/conditions", {"settings": IPG}, {T, C}),
    ("GET", "/sessions/{protocol_session}/protocol", None, {T, C, R}),
    ("GET", "/conditions/{condition}", None, {T, C, R}),
    ("POST", "/conditions/{condition}/ratings", {"phase": "HS", "value": 3}, {T}),
    ("GET", "/conditions/{condition}/ratings", None, {T, R}),
    ("GET", "/conditions/{condition}/recording", None, {T, C, R}),
    ("POST", "/conditions/{condition}/recording", None, {T, C, D}),
    ("GET", "/auth/me", None, {T, C, R, A, D}),
    ("GET", "/study/export", None, {R}),
    ("POST", "/study/exports", {"format": "json", "signals": False}, {R}),
    ("GET", "/study/exports", None, {R}),
    ("GET", "/study/exports/{export}", None, {R}),
    ("GET", "/study/exports/{export}/download", None, {R}),
    ("POST", "/study/imports", None, {R}),
    ("GET", "/study/imports", None, {R}),
    ("GET", "/study/imports/{study_import}", None, {R}),
    ("GET", "/study/table7", None, {R}),
    ("GET", "/study/agreement", None, {R}),
]


@pytest.fixture
def world(client_as, make_user, api_app, db_session_factory):  # type: ignore[no-untyped-def]
    """One client per role (device: a bearer token) and ids of existing resources."""
    clients = {role: client_as(role) for role in (T, C, R, A)}
    token = clients[A].post(f"{API}/service-tokens", json={"name": "matrix-rig"}).json()["token"]
    clients[D] = TestClient(api_app, headers={"Authorization": f"Bearer {token}"})
    subject = new_subject(clients[C])
    session = new_session(clients[C], subject["id"])
    protocol_session = new_session(clients[C], subject["id"], protocol="table8")
    condition = clients[C].post(f"{API}/sessions/{session['id']}/conditions",
                                json={"settings": IPG}).json()
    _, user_id = make_user("therapist")
    api_app.state.job_runner = DeferredRunner(db_session_factory)
    export = clients[R].post(f"{API}/study/exports", json={"format": "json", "signals": False})
    api_app.state.job_runner.run()  # a stored export to download
    study_import = clients[R].post(f"{API}/study/imports", content=b"not a zip",
                                   headers={"Content-Type": "application/zip"}).json()
    ids = {"study_import": study_import["id"], "subject": subject["id"], "session": session["id"], "user": user_id,
           "protocol_session": protocol_session["id"], "condition": condition["id"],
           "export": export.json()["export_id"]}
    return clients, ids


def _fill(value, ids, n):  # type: ignore[no-untyped-def]
    if isinstance(value, str):
        if value.startswith("{") and value.strip("{}") in ids:
            return ids[value.strip("{}")]
        return value.replace("{n}", str(n))
    if isinstance(value, dict):
        return {k: _fill(v, ids, n) for k, v in value.items()}
    return value


def _call(client: TestClient, method: str, path: str, body, ids, n: int):  # type: ignore[no-untyped-def]
    url = API + path.format(**ids)
    return client.request(method, url, json=_fill(body, ids, n) if body is not None else None)


def test_role_matrix(world, anon) -> None:  # type: ignore[no-untyped-def]
    """Every cell of the matrix, against one world (a cell's outcome is admission, which the
    earlier cells' writes do not change); every wrong cell is reported, not only the first."""
    clients, ids = world
    wrong = []
    for method, path, body, allowed in MATRIX:
        res = _call(anon, method, path, body, ids, 0)
        if res.status_code != 401:
            wrong.append(f"{method} {path} anonymous: {res.status_code}")
        for n, role in enumerate(ROLES, start=1):
            res = _call(clients[role], method, path, body, ids, n)
            if role in allowed and res.status_code in (401, 403):
                wrong.append(f"{method} {path} {role}: {res.status_code} {res.text}")
            elif role not in allowed and (res.status_code != 403
                                          or res.json()["error"]["code"] != "forbidden"):
                wrong.append(f"{method} {path} {role}: {res.status_code}, expected 403 forbidden")
    assert not wrong, "\n".join(wrong)


MUTATIONS = [row for row in MATRIX if row[0] != "GET"]


def test_cookie_mutations_need_csrf(world) -> None:  # type: ignore[no-untyped-def]
    """Every mutation of the matrix, by a role it admits, without and with a wrong CSRF token."""
    clients, ids = world
    wrong = []
    for method, path, body, allowed in MUTATIONS:
        role = next(r for r in ROLES if r in allowed and r != D)
        client = clients[role]
        token = client.headers.pop("X-CSRF-Token")
        try:
            for header in (None, token[:-1] + ("A" if token[-1] != "A" else "B")):
                if header is not None:
                    client.headers["X-CSRF-Token"] = header
                res = _call(client, method, path, body, ids, 0)
                if res.status_code != 403 or res.json()["error"]["code"] != "csrf":
                    wrong.append(f"{method} {path} {role} csrf={header is not None}: "
                                 f"{res.status_code}")
        finally:
            client.headers["X-CSRF-Token"] = token
    assert not wrong, "\n".join(wrong)


def test_researcher_read_admission_is_for_reads_only(world) -> None:  # type: ignore[no-untyped-def]
    clients, ids = world
    r = clients[R]
    assert r.get(f"{API}/subjects/{ids['subject']}").status_code == 200
    assert r.patch(f"{API}/subjects/{ids['subject']}", json={"age_years": 50}).status_code == 403
