"""Hardening (issue 22, docs/reliability.md "Hardening"), on SQLite and PostgreSQL where the
database matters: CSV exports neutralise formula-like text and import it back unchanged."""

from __future__ import annotations

import csv
import io
import zipfile

import pytest

from gaitloop.formats.tables_csv import neutralise, restore
from gaitloop.study.package_import import read_package
from tests.api.conftest import API, IPG, new_session, new_subject

# ---------------------------------------------------------------------------------------------
# Item 6: CSV injection

FORMULAS = ["=cmd|' /C calc'!A0", "+1+2", "-2+3", "@SUM(A1:A9)", "\tTAB", "\rCR",
            "=HYPERLINK(\"http://x\")"]
HARMLESS = ["", "plain", "S-07", "-5", "+1.5e3", "3.25", "a=b", "'quoted", "'", "''"]
AMBIGUOUS = ["'=already", "''+x", "'-1"]  # the apostrophe a neutralised cell would carry


@pytest.mark.parametrize("text", FORMULAS)
def test_formula_like_text_gets_an_apostrophe(text: str) -> None:
    assert neutralise(text) == "'" + text
    assert restore(neutralise(text)) == text


@pytest.mark.parametrize("text", HARMLESS + AMBIGUOUS)
def test_neutralisation_round_trips_every_text(text: str) -> None:
    assert restore(neutralise(text)) == text
    if text in HARMLESS:
        assert neutralise(text) == text


def _table(zf: zipfile.ZipFile, name: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(zf.read(f"{name}.csv").decode("utf-8"))))


def test_exported_csv_neutralises_text_and_imports_it_back(client_as) -> None:
    client = client_as("therapist")
    subject = new_subject(client, physiological_settings={**IPG, "hip_offset": -3.0})
    notes = "=cmd|' /C calc'!A0"
    session = new_session(client, subject["id"], hardware_notes=notes)
    settings = {**IPG, "hip_offset": -4.0}
    res = client.post(f"{API}/sessions/{session['id']}/conditions",
                      json={"settings": settings, "label": "@SUM(A1)"})
    assert res.status_code == 201, res.text

    res = client_as("researcher").get(f"{API}/study/export")
    assert res.status_code == 200, res.text
    with zipfile.ZipFile(io.BytesIO(res.content)) as zf:
        sessions, conditions = _table(zf, "sessions"), _table(zf, "conditions")
        subjects = _table(zf, "subjects")
    assert sessions[0]["hardware_notes"] == "'" + notes
    assert conditions[0]["set_group"] == "'@SUM(A1)"
    # numbers stay numbers: a negative setting is not text and is written as is
    assert conditions[0]["hip_offset"] == "-4.0"
    assert subjects[0]["ipg_hip_offset"] == "-3.0"

    tables, _ = read_package(res.content)  # what `gaitloop import package` reads
    assert tables["sessions"][0]["hardware_notes"] == notes
    assert tables["conditions"][0]["set_group"] == "@SUM(A1)"
    assert tables["conditions"][0]["hip_offset"] == -4.0


# ---------------------------------------------------------------------------------------------
# Item 12: security headers, /docs without a CDN, no server header

SECURITY_HEADERS = {"x-frame-options": "DENY", "x-content-type-options": "nosniff",
                    "referrer-policy": "same-origin"}


def _csp(res) -> dict[str, str]:
    return dict(d.strip().split(" ", 1) for d in res.headers["content-security-policy"].split(";"))


def _assert_secured(res) -> dict[str, str]:
    for name, value in SECURITY_HEADERS.items():
        assert res.headers.get(name) == value, (res.request.url, name)
    assert "server" not in res.headers
    assert "strict-transport-security" not in res.headers  # cookies not Secure: plain HTTP
    csp = _csp(res)
    assert csp["frame-ancestors"] == "'none'" and csp["object-src"] == "'none'"
    assert csp["script-src"] == "'self'"
    return csp


@pytest.mark.parametrize("path", ["/", "/js/app.js", f"{API}/auth/me", f"{API}/meta",
                                  f"{API}/subjects", f"{API}/no-such-route", "/docs"])
def test_every_response_carries_the_security_headers(anon, path: str) -> None:
    _assert_secured(anon.get(path))


def test_the_app_may_frame_only_the_viewer_and_runs_no_inline_code(anon, api_app) -> None:
    csp = _assert_secured(anon.get("/"))
    port = api_app.state.settings.viewer_port
    assert csp["frame-src"] == f"http://testserver:{port} https://testserver:{port}"
    assert csp["style-src"] == "'self'" and "unsafe-eval" not in str(csp)
    assert csp["connect-src"] == "'self'"
    # the Host header is the browser's: not a host name, nothing may be framed
    assert _csp(anon.get("/", headers={"host": "x; script-src *"}))["frame-src"] == "'none'"
    html = anon.get("/").text
    assert "<style" not in html and all("src=" in tag for tag in html.split("<script")[1:])


def test_a_500_carries_the_security_headers(api_app) -> None:
    from fastapi.testclient import TestClient

    @api_app.get("/boom")
    def boom() -> None:
        raise RuntimeError("boom")

    api_app.router.routes.insert(0, api_app.router.routes.pop())  # before the UI's "/" mount
    res = TestClient(api_app, raise_server_exceptions=False).get("/boom")
    assert res.status_code == 500
    _assert_secured(res)


def test_hsts_only_when_cookies_are_secure(api_app, tmp_path) -> None:
    from fastapi.testclient import TestClient

    from gaitloop.api import create_app

    settings = api_app.state.settings.model_copy(update={"cookie_secure": True})
    app = create_app(settings)
    app.state.engine.dispose()
    res = TestClient(app, base_url="https://testserver").get("/")
    assert res.headers["strict-transport-security"] == "max-age=31536000"


def test_docs_load_no_script_from_another_site(anon) -> None:
    res = anon.get("/docs")
    assert res.status_code == 200
    assert "cdn" not in res.text and "https://" not in res.text
    csp = _csp(res)
    assert csp["script-src"] == "'self'" and csp["connect-src"] == "'self'"
    import re

    for ref in re.findall(r'(?:src|href)="([^"]+)"', res.text):
        assert ref.startswith("/"), ref
        asset = anon.get(ref)
        assert asset.status_code == 200, ref
        _assert_secured(asset)
    init = anon.get("/docs/init.js").text
    assert f"{API}/openapi.json" in init and '"validatorUrl": null' in init
    assert anon.get(f"{API}/openapi.json").json()["openapi"].startswith("3.1")


def test_serve_sends_no_server_header(monkeypatch, tmp_path) -> None:
    import uvicorn

    from gaitloop.cli.serve import run_server
    from gaitloop.config import AppSettings

    seen: dict = {}
    monkeypatch.setattr(uvicorn, "run", lambda *a, **kw: seen.update(kw))
    run_server(AppSettings(demo=True, data_dir=tmp_path))
    assert seen["server_header"] is False


# ---------------------------------------------------------------------------------------------
# Item 13: passwords, admins and themselves, strict ratings, nested JSON, huge ids, secret key

WEAK = {"short": "shortpw1!", "password12": "password12", "Password2024!": "Password2024!",
        "ten a's": "aaaaaaaaaa", "two letters": "abababababab", "digit run": "1234567890",
        "keyboard run": "qwertyuiop", "welcome": "welcome123", "admin": "admin123456"}


@pytest.mark.parametrize("password", WEAK.values(), ids=WEAK.keys())
def test_weak_passwords_are_refused_wherever_they_are_set(client_as, make_user, password) -> None:
    admin = client_as("admin")
    res = admin.post(f"{API}/users", json={"username": "new.person", "role": "therapist",
                                           "password": password})
    assert res.status_code == 422 and res.json()["error"]["field"] == "password", res.text
    _, uid = make_user("therapist")
    res = admin.patch(f"{API}/users/{uid}", json={"password": password})
    assert res.status_code == 422 and res.json()["error"]["field"] == "password", res.text


def test_a_password_may_not_be_or_contain_the_username(client_as, make_user) -> None:
    admin = client_as("admin")
    for password in ("marta.lopez", "Marta.Lopez-2026", "my-marta.lopez-pw"):
        res = admin.post(f"{API}/users", json={"username": "marta.lopez", "role": "therapist",
                                               "password": password})
        assert res.status_code == 422, password
        assert "username" in res.json()["error"]["message"]
    _, uid = make_user("therapist", username="jan.novak")
    assert admin.patch(f"{API}/users/{uid}", json={"password": "x-jan.novak-x"}).status_code == 422
    # a good phrase passes; a two-letter username inside a long phrase says nothing
    assert admin.post(f"{API}/users", json={"username": "jo", "role": "therapist",
                                            "password": "mojo-horse-battery"}).status_code == 201
    assert admin.patch(f"{API}/users/{uid}",
                       json={"password": "orange-kayak-47-tundra"}).status_code == 200


def test_an_admin_cannot_demote_or_deactivate_themselves(client_as) -> None:
    me, other = client_as("admin"), client_as("admin")
    my_id = me.principal.user_id
    for change in ({"role": "researcher"}, {"active": False}):
        res = me.patch(f"{API}/users/{my_id}", json=change)
        assert res.status_code == 409, res.text
        assert "themselves" in res.json()["error"]["message"]
    assert me.get(f"{API}/auth/me").json()["role"] == "admin"
    assert me.patch(f"{API}/users/{my_id}", json={"display_name": "Me"}).status_code == 200
    assert other.patch(f"{API}/users/{my_id}", json={"role": "researcher"}).status_code == 200


def _condition(client) -> int:
    subject = new_subject(client)
    session = new_session(client, subject["id"])
    res = client.post(f"{API}/sessions/{session['id']}/conditions", json={"settings": IPG})
    return int(res.json()["id"])


@pytest.mark.parametrize("value", [True, False, "2", 2.0])
def test_ratings_are_integers_not_booleans(client_as, value) -> None:
    t = client_as("therapist")
    cid = _condition(t)
    for body in ({"phase": "HS", "value": value}, {"ratings": {"HS": value}}):
        res = t.post(f"{API}/conditions/{cid}/ratings", json=body)
        assert res.status_code == 422, (body, res.text)
    assert t.get(f"{API}/conditions/{cid}/ratings").json()["mine"] == []
    steps = {"HS": 2, "MS": 2, "TO": 2, "MSW": value}
    res = client_as("clinician").post(f"{API}/trials/999999/steps/0/ratings", json=steps)
    assert res.status_code == 422, res.text  # the body is refused before the trial is looked up


def test_deeply_nested_json_is_a_client_error(client_as) -> None:
    t = client_as("therapist")
    cid = _condition(t)
    deep = "[" * 5000 + "]" * 5000
    json_type = {"content-type": "application/json"}
    for path, body in ((f"{API}/subjects", '{"code": ' + deep + "}"),
                       (f"{API}/conditions/{cid}/recording", deep),
                       (f"{API}/conditions/{cid}/recording",
                        '{"sample_rate": 100, "channels": {"gait_index": ' + deep + "}}")):
        res = t.post(path, content=body, headers=json_type)
        assert res.status_code in (400, 422), (path, res.status_code, res.text)
    assert t.get(f"{API}/conditions/{cid}/recording").status_code == 404  # nothing stored


@pytest.mark.parametrize("big", [2**31, 2**63, -(2**63) - 1], ids=["2^31", "2^63", "-2^63-1"])
def test_huge_ids_in_paths_answer_404_on_every_route(api_app, client_as, big) -> None:
    import re

    client = client_as("admin")
    answers = {}
    for path, operations in api_app.openapi()["paths"].items():
        if "{" not in path:
            continue
        for method in operations:
            res = client.request(method, re.sub(r"\{[a-z_]+\}", str(big), path), json={})
            answers[f"{method.upper()} {path}"] = res.status_code
    assert len(answers) > 30
    # such an id names no row, whoever asks (before: 500 from the database on many routes)
    assert {k: v for k, v in answers.items() if v != 404} == {}


def test_huge_ids_in_bodies_and_queries_are_422(client_as) -> None:
    t = client_as("therapist")
    for big in (2**31, 2**63):
        res = t.post(f"{API}/sessions", json={"subject_id": big, "kind": "data_collection"})
        assert res.status_code == 422, res.text
        res = t.get(f"{API}/sessions", params={"offset": big})
        assert res.status_code == 422, res.text
        res = client_as("clinician").post(f"{API}/trials", json={"subject_id": big,
                                                                 "scenario": 1})
        assert res.status_code == 422, res.text


def test_the_secret_key_must_be_long(tmp_path) -> None:
    import typer

    from gaitloop.cli.serve import run_server
    from gaitloop.config import AppSettings, ConfigError

    with pytest.raises(ConfigError, match="at least 32"):
        AppSettings(secret_key="k" * 31, data_dir=tmp_path).require_secret_key()
    with pytest.raises(typer.BadParameter, match="at least 32"):
        run_server(AppSettings(secret_key="s3cret", data_dir=tmp_path))
    key = "k" * 32
    assert AppSettings(secret_key=key, data_dir=tmp_path).require_secret_key() == key


# ---------------------------------------------------------------------------------------------
# Item 11: NUL characters, non-finite settings confirmed by a device

NUL = "S-\u0000-1"


def test_nul_characters_in_text_are_422_and_store_nothing(client_as, anon) -> None:
    t = client_as("therapist")
    res = t.post(f"{API}/subjects", json={"code": NUL, "height_cm": 175, "weight_kg": 70,
                                          "age_years": 40, "sex": "female"})
    assert res.status_code == 422 and "NUL" in res.json()["error"]["message"], res.text
    assert t.get(f"{API}/subjects").json() == []
    subject = new_subject(t)
    for body in ({"code": NUL}, {"sex": "x\u0000"}):
        assert t.patch(f"{API}/subjects/{subject['id']}", json=body).status_code == 422
    session = new_session(t, subject["id"])
    res = t.patch(f"{API}/sessions/{session['id']}", json={"hardware_notes": "belt\u0000 loose"})
    assert res.status_code == 422, res.text
    res = t.post(f"{API}/sessions/{session['id']}/conditions",
                 json={"settings": IPG, "label": "\u0000"})
    assert res.status_code == 422, res.text
    assert t.get(f"{API}/sessions/{session['id']}").json()["hardware_notes"] == ""
    res = anon.post(f"{API}/auth/login", json={"username": "a\u0000b", "password": "x" * 12})
    assert res.status_code == 422, res.text
    assert t.get(f"{API}/sessions", params={"subject": "S\x00"}).status_code == 422
    # an escaped backslash before "u0000" is text, not a NUL
    res = t.patch(f"{API}/sessions/{session['id']}", json={"hardware_notes": "C:\\u0000"})
    assert res.status_code == 200 and res.json()["hardware_notes"] == "C:\\u0000"


@pytest.fixture
def external_trial(client_as, db_session_factory) -> tuple[object, int]:
    from fastapi.testclient import TestClient

    from gaitloop.db.models import ModelVersion
    from gaitloop.viz.demo import demo_model

    model, _ = demo_model()
    with db_session_factory() as db:
        db.add(ModelVersion(version=901, status="ready", active=True,
                            parameters=model.to_dict(), hyperparameters=model.hyper.to_dict()))
        db.commit()
    clin = client_as("clinician")
    subject = new_subject(clin)
    res = clin.post(f"{API}/trials", json={"subject_id": subject["id"], "device": "external",
                                           "initial_settings": IPG})
    assert res.status_code == 201, res.text
    token = client_as("admin").post(f"{API}/service-tokens", json={"name": "rig-1"}).json()
    device = TestClient(clin.app, headers={"Authorization": f"Bearer {token['token']}"})
    return device, int(res.json()["id"])


@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_a_device_cannot_confirm_a_non_finite_setting(external_trial, bad: str) -> None:
    import json

    device, tid = external_trial
    body = json.dumps({"settings": {**IPG, "knee_rom": 0.0}}).replace("0.0", bad, 1)
    assert bad in body
    res = device.post(f"{API}/devices/{tid}/settings", content=body,
                      headers={"content-type": "application/json"})
    assert res.status_code == 422, res.text
    assert res.json()["error"]["field"] == "settings.knee_rom"
