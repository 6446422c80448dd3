"""Schemas of live trials and device ingest."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, FiniteFloat

from gaitloop.web.schemas import LiveStrategy, RatingValue, RowId

__all__ = ["ApplyIn", "DeviceSettingsIn", "ResponseIn", "SamplesIn", "StepRatingsIn", "TrialIn"]


class TrialIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    subject_id: RowId
    device: Literal["virtual", "external"] = "virtual"
    initial_settings: dict[str, float] | None = Field(
        None, description="physical settings by key; required unless a virtual scenario is given"
    )
    scenario: int | None = Field(None, ge=1, le=10, description="paper Table VI, 1–10")
    speedup: float = Field(1.0, ge=0.1, le=200, description="virtual device: × real time")
    strategy: LiveStrategy | None = None
    model_id: RowId | None = Field(None, description="a ready model; the active one if omitted")


class ResponseIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    answer: Literal["agree", "disagree", "unsure"]
    reason: str | None = Field(None, max_length=2000)
    client_id: str = Field(min_length=1, max_length=64, description="idempotency key")


class ApplyIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    settings: dict[str, float] | None = Field(
        None, description="the clinician's own change (changed keys only); omit to apply the "
        "recommendation"
    )


class StepRatingsIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    HS: RatingValue
    MS: RatingValue
    TO: RatingValue
    MSW: RatingValue


class SamplesIn(BaseModel):
    """A chunk of samples from a robot adapter (channel names and units as in data-formats)."""

    model_config = ConfigDict(extra="forbid")

    sample_rate: float = Field(ge=100, le=5000)
    channels: dict[str, list[float]]


class DeviceSettingsIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    settings: dict[str, FiniteFloat] = Field(
        description="settings now in effect on the robot (finite numbers: NaN and ±inf are 422)")
