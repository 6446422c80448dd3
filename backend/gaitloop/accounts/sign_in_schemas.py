"""Schemas of sign-in, the current principal and device service tokens."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from gaitloop.web.schemas import UTCTime

__all__ = ["LoginIn", "LoginOut", "MeOut", "TokenCreatedOut", "TokenIn", "TokenOut"]


class LoginIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    username: str = Field(min_length=1, max_length=64)
    password: str = Field(min_length=1, max_length=1024)


class MeOut(BaseModel):
    """The caller: a user (cookie session) or a device (bearer token)."""

    id: int | None
    username: str
    display_name: str
    role: str
    kind: str


class LoginOut(BaseModel):
    user: MeOut
    csrf_token: str = Field(description="Also in the readable gaitloop_csrf cookie.")
    expires_at: UTCTime


class TokenIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=2, max_length=64, pattern=r"^[a-z0-9][a-z0-9._-]{1,63}$")
    scope: str = Field("ingest", pattern=r"^ingest$")


class TokenOut(BaseModel):
    id: int
    name: str
    scope: str
    created_at: UTCTime
    revoked_at: UTCTime | None


class TokenCreatedOut(TokenOut):
    token: str = Field(description="The bearer token. Shown once: it is not stored.")
