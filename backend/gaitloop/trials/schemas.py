"""Schemas of live trials and device ingest."""

from __future__ import annotations

from typing import Any, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, FiniteFloat

from gaitloop.web.schemas import LiveStrategy, RatingValue, RowId

__all__ = [
    "ApplyIn",
    "DeviceSettingsIn",
    "DeviceSettingsOut",
    "PhysiologicalOut",
    "RecommendRequestedOut",
    "ResponseIn",
    "ResponseOut",
    "SamplesIn",
    "SamplesOut",
    "StepRatingsIn",
    "StepRatingsOut",
    "StepStateOut",
    "TrialIn",
    "TrialListItemOut",
    "TrialStateOut",
]


Device = Literal["virtual", "external"]
DEVICES: tuple[str, ...] = get_args(Device)
#: What the UI calls each device (GET /meta).
DEVICE_LABELS: dict[str, str] = {"virtual": "Virtual Lokomat", "external": "Robot adapter"}
#: The virtual device's speed-up (× real time): the range a trial accepts, and the choices the UI
#: offers (the external device runs in real time).
SPEEDUP_MIN = 0.1
SPEEDUP_MAX = 200.0
VIRTUAL_SPEEDUPS: tuple[float, ...] = (1, 10, 100, 200)
assert tuple(DEVICE_LABELS) == DEVICES
assert all(SPEEDUP_MIN <= v <= SPEEDUP_MAX for v in VIRTUAL_SPEEDUPS)


class TrialIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    subject_id: RowId
    device: Device = "virtual"
    initial_settings: dict[str, float] | None = Field(
        None, description="physical settings by key; required unless a virtual scenario is given"
    )
    scenario: int | None = Field(None, ge=1, le=10, description="paper Table VI, 1–10")
    speedup: float = Field(1.0, ge=SPEEDUP_MIN, le=SPEEDUP_MAX,
                           description="virtual device: × real time")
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


class TrialSubjectOut(BaseModel):
    id: int
    code: str
    height_cm: float
    weight_kg: float
    safety_bounds: dict[str, Any] | None = Field(description="{setting: [lo, hi]}")


class ModelRefOut(BaseModel):
    id: int
    version: int


class StepStateOut(BaseModel):
    """Step ``index``: the condition walked after ``index`` adaptations, its recommendation,
    the clinician's response and the change applied."""

    index: int
    condition_id: int
    model_id: int | None
    strategy: str | None
    measured: bool
    recommendation: dict[str, Any] | None = Field(
        description="setting, direction, from, to, proposed settings…; or stop")
    algorithm_stop: bool | None
    response: str | None = Field(description="agree | disagree | unsure")
    response_reason: str | None
    response_by: str | None = Field(description="the responder's username")
    response_at: str | None
    applied_settings: dict[str, float] | None
    applied_change: dict[str, Any] | None = Field(description="{source, changes: {key: {from, "
                                                              "to}}}")
    applied_at: str | None
    ratings_sum: int | None
    therapist_physiological: bool | None


class TrialStateOut(BaseModel):
    """Everything a client needs to draw a trial (also the SSE ``state`` event)."""

    id: int
    state: str = Field(description="running | finished | aborted")
    phase: str = Field(description="measuring | awaiting_ratings | awaiting_response | finished")
    subject: TrialSubjectOut
    session_id: int
    device: str
    scenario: int | None
    speedup: float
    strategy: str
    model: ModelRefOut | None
    initial_settings: dict[str, float]
    current_settings: dict[str, float]
    fixed_settings: dict[str, float]
    steps: list[StepStateOut]
    outcome: dict[str, Any] | None = Field(description="set when the trial finishes")
    started_at: str | None
    finished_at: str | None


class TrialListItemOut(BaseModel):
    id: int
    subject: str = Field(description="the subject's code")
    state: str
    device: str
    scenario: int | None
    strategy: str
    model_id: int | None
    started_at: str | None
    outcome: dict[str, Any] | None


class ResponseOut(BaseModel):
    step: int
    response: str | None
    reason: str | None
    client_id: str | None
    duplicate: bool = Field(description="this client_id was logged already: nothing changed")


class StepRatingsOut(BaseModel):
    step: int
    ratings_sum: int | None


class RecommendRequestedOut(BaseModel):
    step: int
    requested: bool


class PhysiologicalOut(BaseModel):
    step: int
    therapist_physiological: bool


class SamplesOut(BaseModel):
    """What became of a chunk: ``progress`` (0–1) while a step is measured, ``measured_step``
    once the chunk completed its measurement."""

    accepted: int
    measuring: bool
    progress: float | None = None
    measured_step: int | None = None


class DeviceSettingsOut(BaseModel):
    step: int
    measuring: bool
