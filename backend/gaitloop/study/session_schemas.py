"""Schemas of study sessions, conditions and the guided protocol."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from gaitloop.web.schemas import RowId, UTCTime

__all__ = [
    "ConditionIn",
    "ConditionOut",
    "ProtocolOut",
    "ProtocolSetOut",
    "SessionIn",
    "SessionOut",
    "SessionPatch",
    "TimerIn",
    "TimerOut",
    "WalkIn",
    "WalkOut",
]


class SessionIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    subject_id: RowId
    kind: Literal["data_collection", "closed_loop"]
    protocol: Literal["table8", "multi_deviation"] | None = Field(
        None, description="plan 32 conditions relative to the IPG: the paper's Table VIII, or "
        "multi_deviation (sets 2–32 each move 2–4 random settings by 1–3 grid steps)")
    seed: int | None = Field(
        None, ge=0, lt=2**32, description="multi_deviation only: the design seed (default 0); "
        "with the subject code it fixes the plan")
    ipg_settings: dict[str, float] | None = Field(
        None, description="the IPG (seven adapted settings); default: the subject's")
    fixed_settings: dict[str, float] | None = Field(
        None, description="guidance_force (%, default 100) and pelvic (cm, default 0)")
    hardware_notes: str = Field("", max_length=4000)


class SessionPatch(BaseModel):
    """Finish or abort an open session, or edit its hardware notes."""

    model_config = ConfigDict(extra="forbid")

    status: Literal["finished", "aborted"] | None = None
    hardware_notes: str | None = Field(None, max_length=4000)


class ConditionIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    settings: dict[str, float] = Field(
        description="the seven adapted settings by key; guidance_force/pelvic optional",
        examples=[{"hip_rom": 41, "hip_offset": 3, "knee_rom": 59, "knee_offset": 2,
                   "speed": 2.0, "orthosis_speed": 0.6, "bws": 25}],
    )
    label: str = Field("", max_length=128)


class ConditionOut(BaseModel):
    id: int
    session_id: int
    index: int
    settings: dict[str, float]
    protocol_set: int | None
    label: str
    plan: dict[str, Any] | None
    has_recording: bool
    created_at: UTCTime


class SessionOut(BaseModel):
    id: int
    subject_id: int
    kind: str
    status: str
    operator_id: int | None
    protocol: str | None
    ipg_settings: dict[str, float] | None
    fixed_settings: dict[str, float]
    hardware_notes: str
    source: str
    started_at: UTCTime
    ended_at: UTCTime | None
    conditions: list[ConditionOut] | None = Field(
        None, description="included by GET /sessions/{id}")


class ProtocolSetOut(BaseModel):
    condition_id: int
    set: int
    group: str
    label: str
    target: dict[str, float] = Field(description="the settings to walk (all nine)")
    requested: dict[str, float]
    adjusted: list[dict[str, Any]] = Field(
        description="settings moved to the grid, the device range or the safety bounds")
    clipped: bool
    no_change: bool
    same_target_as: list[int] = Field(
        default_factory=list, description="other sets of the protocol with exactly these "
        "settings (a target clipped to the device range or the safety bounds can coincide with "
        "another set's): walking both repeats one condition")
    has_recording: bool
    phases_rated: list[str] = Field(description="phases the caller has rated")
    complete: bool = Field(description="rated in all four phases (by the caller, if a rater)")
    started_at: str | None = Field(None, description="the set's walk started (server clock, UTC)")
    steady_at: str | None = Field(
        None, description="its rating window opened (server clock, UTC); none: transient_s "
        "after started_at")


class ProtocolOut(BaseModel):
    session_id: int
    protocol: str
    bws_basis: str
    total: int
    done: int
    current: ProtocolSetOut | None = Field(description="the first set not yet complete")
    sets: list[ProtocolSetOut]
    now: str = Field(description="the server's clock when it answered (UTC), for the set timers")


class TimerIn(BaseModel):
    phase: Literal["transient", "rating"] = Field(
        description="transient: the set's walk starts now; rating: its rating window opens now")


class TimerOut(BaseModel):
    condition_id: int
    started_at: str | None
    steady_at: str | None
    now: str


class WalkIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    condition_id: int
    speedup: float = Field(1.0, ge=0.1, le=200, description="× real time")


class WalkOut(BaseModel):
    session_id: int
    condition_id: int
    speedup: float
    walking: bool = Field(description="the virtual Lokomat walks the condition (once committed)")
