"""Live `gaitloop serve`: a rotating X-Forwarded-For from 127.0.0.1 does not escape the limit."""
from __future__ import annotations

import httpx


def test_live_server_ignores_forwarded_for_by_default(live_server) -> None:  # type: ignore[no-untyped-def]
    codes = [httpx.post(f"{live_server.url}/api/v1/auth/login",
                        json={"username": f"guess{i}", "password": "x"},
                        headers={"X-Forwarded-For": f"203.0.113.{i + 1}"}, timeout=10).status_code
             for i in range(22)]
    assert codes[:20] == [401] * 20 and codes[20:] == [429, 429]
