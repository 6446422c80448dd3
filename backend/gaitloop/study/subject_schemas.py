"""Schemas of subjects (pseudonymous participants)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from gaitloop.web.schemas import UTCTime

__all__ = ["Sex", "SubjectIn", "SubjectOut", "SubjectPatch"]

Sex = Literal["female", "male", "other", "unknown"]
Bounds = dict[str, tuple[float, float]]


class SubjectIn(BaseModel):
    """A new subject. ``code`` is a pseudonym (see docs/api.md for the rules)."""

    model_config = ConfigDict(extra="forbid")

    code: str = Field(max_length=64, examples=["S-07"])
    height_cm: float = Field(gt=100, le=230, description="cm")
    weight_kg: float = Field(gt=20, le=200, description="kg")
    age_years: int = Field(ge=1, le=120)
    sex: Sex = "unknown"
    safety_bounds: Bounds = Field(
        default_factory=dict,
        description="per adapted setting [lo, hi] in physical units, inside the device range",
        examples=[{"knee_rom": [40, 65]}],
    )
    physiological_settings: dict[str, float] | None = Field(
        None, description="initial physiological gait (IPG): all seven adapted settings"
    )


class SubjectPatch(BaseModel):
    """Only the fields given change (``safety_bounds`` replaces the whole mapping)."""

    model_config = ConfigDict(extra="forbid")

    code: str | None = Field(None, max_length=64)
    height_cm: float | None = Field(None, gt=100, le=230)
    weight_kg: float | None = Field(None, gt=20, le=200)
    age_years: int | None = Field(None, ge=1, le=120)
    sex: Sex | None = None
    safety_bounds: Bounds | None = None
    physiological_settings: dict[str, float] | None = None


class SubjectOut(BaseModel):
    id: int
    code: str
    height_cm: float
    weight_kg: float
    age_years: int
    sex: str
    safety_bounds: dict[str, list[float]]
    physiological_settings: dict[str, float] | None
    created_at: UTCTime
