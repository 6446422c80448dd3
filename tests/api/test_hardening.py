"""Hardening (issue 22, docs/reliability.md "Hardening"), on SQLite and PostgreSQL where the
database matters: CSV exports neutralise formula-like text and import it back unchanged."""

from __future__ import annotations

import csv
import io
import zipfile

import pytest

from gaitloop.services.export_csv import neutralise, restore
from gaitloop.services.imports import read_package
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
