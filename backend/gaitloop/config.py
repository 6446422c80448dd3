"""Configuration from the environment (prefix ``GAITLOOP_``), read once through ``get_settings()``.

Nothing reads the environment at import time: call ``get_settings()`` where a value is needed, and
``get_settings.cache_clear()`` in tests that change the environment.
"""

from __future__ import annotations

import ipaddress
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

__all__ = ["MIN_SECRET_KEY_LENGTH", "AppSettings", "ConfigError", "get_settings"]

#: the shortest secret key accepted (a guessable key would let anyone forge what it signs)
MIN_SECRET_KEY_LENGTH = 32


class ConfigError(ValueError):
    """The configuration cannot run the application."""


class AppSettings(BaseSettings):
    """Deployment configuration.

    Every field is read from ``GAITLOOP_<FIELD>`` (case-insensitive), e.g. ``GAITLOOP_DATABASE_URL``.
    """

    model_config = SettingsConfigDict(env_prefix="GAITLOOP_", extra="ignore")

    database_url: str = Field(
        "sqlite:///var/gaitloop.db",
        description="SQLAlchemy URL; SQLite (embedded, one process) or postgresql+psycopg://…",
    )
    secret_key: SecretStr | None = Field(
        None, description="Server secret for session tokens; required unless demo mode is on."
    )
    demo: bool = Field(False, description="Demo mode: demo accounts, a generated secret key.")
    demo_password: SecretStr | None = Field(
        None, description="Password for every demo account instead of generated ones."
    )
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    viewer_port: int | None = Field(
        None, ge=1, le=65535,
        description="Port of the viser 3D viewer; default: GAITLOOP_PORT + 81 (8081 for 8000), so "
        "a second instance on another port gets its own viewer port too.")
    viewer_enabled: bool = True
    data_dir: Path = Field(Path("var"), description="Writable directory for local state.")
    workers: int = Field(1, ge=1, description="uvicorn worker processes (PostgreSQL only if >1).")
    session_hours: float = Field(12.0, gt=0, description="Lifetime of a sign-in session.")
    cookie_secure: bool = Field(False, description="Mark cookies Secure (set behind HTTPS).")
    trusted_proxies: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Addresses or networks (CIDR) of reverse proxies whose X-Forwarded-For is "
        "believed, comma-separated; empty (the default): the header is never believed.",
    )
    thread_pool: int = Field(
        100, ge=2, description="Worker threads for sync routes and SSE polls, per process."
    )
    log_level: str = "info"
    job_queue: Literal["local", "procrastinate"] = Field(
        "local",
        description="local: a spawned worker process in the app; procrastinate: PostgreSQL queue "
        "served by `gaitloop worker` processes",
    )
    event_bus: Literal["auto", "inprocess", "postgres"] = Field(
        "auto", description="auto: LISTEN/NOTIFY on PostgreSQL, in-process on SQLite"
    )

    @field_validator("trusted_proxies", mode="before")
    @classmethod
    def _parse_proxies(cls, value: object) -> object:
        if isinstance(value, str):
            value = [item.strip() for item in value.split(",") if item.strip()]
        if isinstance(value, list | tuple):
            for item in value:
                try:
                    ipaddress.ip_network(str(item), strict=False)
                except ValueError:
                    raise ConfigError(
                        f"GAITLOOP_TRUSTED_PROXIES: {item!r} is not an IP address or network"
                    ) from None
            return [str(item) for item in value]
        return value

    @model_validator(mode="after")
    def _check(self) -> AppSettings:
        if self.viewer_port is None:
            self.viewer_port = self.port + 81 if self.port + 81 <= 65535 else self.port - 81
        if self.workers > 1 and self.is_sqlite:
            raise ConfigError("GAITLOOP_WORKERS > 1 needs PostgreSQL; SQLite runs one process")
        if self.is_sqlite and (self.job_queue == "procrastinate" or self.event_bus == "postgres"):
            raise ConfigError("the procrastinate queue and the postgres event bus need PostgreSQL")
        return self

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")

    def require_secret_key(self) -> str:
        """The secret key (at least :data:`MIN_SECRET_KEY_LENGTH` characters); in demo mode one
        is generated once and kept in ``data_dir``."""
        if self.secret_key is not None:
            key = self.secret_key.get_secret_value()
            if len(key.strip()) < MIN_SECRET_KEY_LENGTH:
                raise ConfigError(
                    f"GAITLOOP_SECRET_KEY must have at least {MIN_SECRET_KEY_LENGTH} characters "
                    "(make one with: python -c 'import secrets; print(secrets.token_urlsafe(48))')")
            return key
        if not self.demo:
            raise ConfigError("GAITLOOP_SECRET_KEY is required unless GAITLOOP_DEMO=1")
        import secrets

        path = self.data_dir / "secret_key"
        if path.exists():
            return path.read_text().strip()
        self.data_dir.mkdir(parents=True, exist_ok=True)
        key = secrets.token_urlsafe(48)
        path.write_text(key)
        path.chmod(0o600)
        return key


@lru_cache(maxsize=1)
def get_settings() -> AppSettings:
    """The process-wide settings, read from the environment on first call."""
    return AppSettings()
