"""Configuration: GAITLOOP_ prefix, defaults, secret key rules, nothing read at import."""

from __future__ import annotations

import pytest

from gaitloop.config import AppSettings, ConfigError, get_settings


def test_defaults(monkeypatch: pytest.MonkeyPatch) -> None:
    for k in ("GAITLOOP_DATABASE_URL", "GAITLOOP_PORT", "GAITLOOP_HOST", "GAITLOOP_VIEWER_PORT"):
        monkeypatch.delenv(k, raising=False)
    s = AppSettings()
    assert s.database_url == "sqlite:///var/gaitloop.db"
    assert (s.host, s.port, s.viewer_port) == ("127.0.0.1", 8000, 8081)


def test_the_viewer_port_follows_the_app_port(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("GAITLOOP_VIEWER_PORT", raising=False)
    monkeypatch.setenv("GAITLOOP_PORT", "9000")
    assert AppSettings().viewer_port == 9081  # a second instance does not take the first's
    monkeypatch.setenv("GAITLOOP_VIEWER_PORT", "7000")
    assert AppSettings().viewer_port == 7000
    assert AppSettings(port=65500).viewer_port == 7000
    monkeypatch.delenv("GAITLOOP_VIEWER_PORT")
    assert AppSettings(port=65500).viewer_port == 65419


def test_env_prefix_and_cache(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GAITLOOP_PORT", "9001")
    assert get_settings().port == 9001
    monkeypatch.setenv("GAITLOOP_PORT", "9002")
    assert get_settings().port == 9001  # cached until cleared
    get_settings.cache_clear()
    assert get_settings().port == 9002


def test_secret_key_required_unless_demo(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError):
        AppSettings(secret_key=None, demo=False, data_dir=tmp_path).require_secret_key()
    demo = AppSettings(secret_key=None, demo=True, data_dir=tmp_path)
    key = demo.require_secret_key()
    assert len(key) > 40 and demo.require_secret_key() == key  # generated once, then reused


def test_several_workers_need_postgres() -> None:
    with pytest.raises(ValueError):
        AppSettings(database_url="sqlite:///x.db", workers=2)
