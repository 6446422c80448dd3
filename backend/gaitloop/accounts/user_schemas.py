"""Schemas of user administration."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from gaitloop.web.schemas import UTCTime

__all__ = ["Role", "UserIn", "UserOut", "UserPatch"]

Role = Literal["therapist", "clinician", "researcher", "admin"]


class UserIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    username: str = Field(min_length=2, max_length=64)
    role: Role
    password: str = Field(min_length=1, max_length=1024)
    display_name: str = Field("", max_length=128)


class UserPatch(BaseModel):
    """Only the fields given change; ``password`` resets the password (and signs the user out)."""

    model_config = ConfigDict(extra="forbid")

    role: Role | None = None
    active: bool | None = None
    display_name: str | None = Field(None, max_length=128)
    password: str | None = Field(None, min_length=1, max_length=1024)


class UserOut(BaseModel):
    id: int
    username: str
    display_name: str
    role: str
    active: bool
    created_at: UTCTime | None = None
