"""The login limit counts the connection's address; X-Forwarded-For only from trusted proxies
(``GAITLOOP_TRUSTED_PROXIES``, issue 22 item 13)."""

from __future__ import annotations

import re
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from pydantic import ValidationError
from starlette.requests import Request

from gaitloop.accounts.sign_in import LoginLimits
from gaitloop.accounts.sign_in_endpoints import client_address
from gaitloop.config import AppSettings
from tests.api.conftest import API, PASSWORD
from tests.conftest import LiveServer

ROOT = Path(__file__).resolve().parents[2]


def _request(peer: str, *forwarded: str) -> Request:
    headers = [(b"x-forwarded-for", value.encode()) for value in forwarded]
    return Request({"type": "http", "method": "POST", "path": "/", "headers": headers,
                    "client": (peer, 40000)})


def _guess_from_many_addresses(app: FastAPI, peer: str, n: int) -> list[int]:
    client = TestClient(app, client=(peer, 40000))
    return [client.post(f"{API}/auth/login", json={"username": f"guess{i}", "password": "x"},
                        headers={"X-Forwarded-For": f"203.0.113.{i + 1}"}).status_code
            for i in range(n)]


def test_forwarded_for_from_localhost_is_not_believed_by_default(api_app) -> None:  # type: ignore[no-untyped-def]
    assert api_app.state.settings.trusted_proxies == []
    api_app.state.login_limits = LoginLimits(per_username=100, per_client=3, window_s=300)
    # A fresh X-Forwarded-For for every guess does not make a fresh client.
    assert _guess_from_many_addresses(api_app, "127.0.0.1", 5) == [401, 401, 401, 429, 429]


def test_forwarded_for_from_a_trusted_proxy_names_the_client(api_app, make_user) -> None:  # type: ignore[no-untyped-def]
    api_app.state.settings = api_app.state.settings.model_copy(
        update={"trusted_proxies": ["127.0.0.1"]})
    api_app.state.login_limits = LoginLimits(per_username=100, per_client=3, window_s=300)
    # Behind the proxy each address is its own client ...
    assert _guess_from_many_addresses(api_app, "127.0.0.1", 5) == [401] * 5
    # ... and one address guessing again and again is limited.
    proxy = TestClient(api_app, client=("127.0.0.1", 40000))
    codes = [proxy.post(f"{API}/auth/login", json={"username": f"again{i}", "password": "x"},
                        headers={"X-Forwarded-For": "198.51.100.7"}).status_code
             for i in range(4)]
    assert codes == [401, 401, 401, 429]
    name, _ = make_user("therapist")
    ok = proxy.post(f"{API}/auth/login", json={"username": name, "password": PASSWORD},
                    headers={"X-Forwarded-For": "198.51.100.8"})
    assert ok.status_code == 200
    # A peer that is not the proxy is counted as itself whatever it claims.
    stranger = TestClient(api_app, client=("192.0.2.50", 40000))
    codes = [stranger.post(f"{API}/auth/login", json={"username": f"s{i}", "password": "x"},
                           headers={"X-Forwarded-For": f"203.0.113.{i + 100}"}).status_code
             for i in range(4)]
    assert codes == [401, 401, 401, 429]


def test_served_image_limits_a_client_that_rotates_forwarded_for(tmp_path: Path) -> None:
    """``gaitloop serve`` as the image runs it (Dockerfile's ``FORWARDED_ALLOW_IPS``): 21 guesses
    from 127.0.0.1, each with a fresh X-Forwarded-For, meet the per-client limit (20)."""
    match = re.search(r'FORWARDED_ALLOW_IPS=("[^"]*"|\S*)', (ROOT / "Dockerfile").read_text())
    assert match is not None
    server = LiveServer(tmp_path, extra_env={"FORWARDED_ALLOW_IPS": match.group(1).strip("\"'")})
    try:
        limit = LoginLimits().per_client
        codes = [httpx.post(f"{server.url}{API}/auth/login",
                            json={"username": f"guess{i}", "password": "x"},
                            headers={"X-Forwarded-For": f"203.0.113.{i + 1}"},
                            timeout=30).status_code
                 for i in range(limit + 1)]
    finally:
        server.stop()
    assert codes == [401] * limit + [429]


def test_client_address_reads_forwarded_for_right_to_left() -> None:
    proxies = ["10.0.0.0/8", "::1"]
    assert client_address(_request("192.0.2.1", "198.51.100.7"), proxies) == "192.0.2.1"
    assert client_address(_request("10.1.2.3", "198.51.100.7"), proxies) == "198.51.100.7"
    # The client may write anything on the left; the proxy appends what it saw on the right.
    assert client_address(_request("10.1.2.3", "1.1.1.1, 198.51.100.7"), proxies) == "198.51.100.7"
    # Chains of our own proxies are skipped, across repeated headers too.
    assert client_address(_request("::1", "198.51.100.7, 10.0.0.5", "10.9.9.9"),
                          proxies) == "198.51.100.7"
    # Nothing usable: the peer itself.
    assert client_address(_request("10.1.2.3"), proxies) == "10.1.2.3"
    assert client_address(_request("10.1.2.3", "10.0.0.2, "), proxies) == "10.1.2.3"
    # No trusted proxies: never believed, not even from localhost.
    assert client_address(_request("127.0.0.1", "198.51.100.7"), []) == "127.0.0.1"


def test_trusted_proxies_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GAITLOOP_TRUSTED_PROXIES", raising=False)
    assert AppSettings().trusted_proxies == []
    monkeypatch.setenv("GAITLOOP_TRUSTED_PROXIES", "127.0.0.1, 172.16.0.0/12,::1")
    assert AppSettings().trusted_proxies == ["127.0.0.1", "172.16.0.0/12", "::1"]
    monkeypatch.setenv("GAITLOOP_TRUSTED_PROXIES", "")
    assert AppSettings().trusted_proxies == []
    monkeypatch.setenv("GAITLOOP_TRUSTED_PROXIES", "proxy.local")
    with pytest.raises(ValidationError, match="not an IP address or network"):
        AppSettings()
