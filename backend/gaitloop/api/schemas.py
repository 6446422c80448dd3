"""Response bodies of the app's own routes: reference data (``/meta``), health and the 3D
viewer's address."""

from __future__ import annotations

from pydantic import BaseModel, Field

__all__ = ["HealthOut", "MetaOut", "ViewerOut"]


class SettingSpecOut(BaseModel):
    key: str
    label: str
    unit: str
    step: float = Field(description="the device's step")
    lo: float
    hi: float
    decimals: int
    resolution: float
    input_step: float
    symbol: str | None = Field(description="s1…s7 for the adapted settings (paper Table I)")


class FixedSettingOut(SettingSpecOut):
    default: float


class PhaseOut(BaseModel):
    code: str
    label: str
    window: list[float] = Field(description="the phase's gait-index window (Fig. 5)")


class RatingMeaningOut(BaseModel):
    value: int
    meaning: str


class ObservationOut(BaseModel):
    name: str
    label: str


class ScenarioRuleOut(BaseModel):
    setting: str
    direction: int


class ScenarioOut(BaseModel):
    number: int
    title: str
    observations: list[str]
    rule: list[ScenarioRuleOut] = Field(description="the therapists' expected adaptation")


class StrategyOut(BaseModel):
    name: str
    label: str
    live: bool = Field(description="a live trial may run it")
    default: bool
    reads_ratings: bool = Field(description="it waits for the walk's ratings")


class StopReasonOut(BaseModel):
    code: str
    headline: str
    explanation: str


class EventKindOut(BaseModel):
    kind: str
    meaning: str
    persisted: bool = Field(description="false: ephemeral (live plots), never replayed")


class TimingOut(BaseModel):
    transient_s: float
    rating_window_s: float
    trial_measure_s: float
    no_samples_s: int = Field(description="seconds without a sample before the live view warns")


class SubjectCodeOut(BaseModel):
    pattern: str
    rule: str


class RoleOut(BaseModel):
    name: str
    label: str


class ProtocolOut(BaseModel):
    name: str
    label: str
    description: str
    default: bool


class DeviceOut(BaseModel):
    name: str
    label: str
    speedups: list[float] | None = Field(description="the speed-ups (× real time) the UI "
                                                     "offers; null: real time only")


class SpeedupRangeOut(BaseModel):
    min: float
    max: float


class AnswerOut(BaseModel):
    value: str
    label: str


class JobStatusOut(BaseModel):
    status: str
    label: str
    final: bool = Field(description="the job never changes again")


class NumberLimitsOut(BaseModel):
    min: float | None
    min_exclusive: bool
    max: float | None
    max_exclusive: bool


class SubjectFieldsOut(BaseModel):
    height_cm: NumberLimitsOut
    weight_kg: NumberLimitsOut
    age_years: NumberLimitsOut
    sex: list[str]
    sex_default: str
    code_max_length: int


class SessionKindOut(BaseModel):
    name: str
    label: str


class MetaOut(BaseModel):
    settings: list[SettingSpecOut]
    fixed_settings: list[FixedSettingOut]
    phases: list[PhaseOut]
    ratings: list[RatingMeaningOut]
    observations: list[ObservationOut]
    scenarios: list[ScenarioOut]
    strategies: list[StrategyOut]
    stop_reasons: list[StopReasonOut]
    event_kinds: list[EventKindOut]
    timing: TimingOut
    subject_code: SubjectCodeOut
    roles: list[RoleOut]
    protocols: list[ProtocolOut]
    devices: list[DeviceOut]
    speedup: SpeedupRangeOut
    answers: list[AnswerOut]
    job_statuses: list[JobStatusOut]
    subject_fields: SubjectFieldsOut
    session_kinds: list[SessionKindOut]


class HealthErrorOut(BaseModel):
    code: str
    message: str
    field: str | None


class HealthOut(BaseModel):
    """``ok``, or ``degraded`` (503) with the reason and the error answer."""

    status: str = Field(description="ok | degraded")
    database: str = Field(description="ok | unreachable")
    disk: str | None = Field(None, description="ok | full (absent when the database is "
                                               "unreachable)")
    reason: str | None = None
    version: str
    error: HealthErrorOut | None = None


class ViewerOut(BaseModel):
    enabled: bool = Field(description="false (GAITLOOP_VIEWER_ENABLED=0): show no iframe")
    url: str = Field(description="opens the viewer on this trial")
    trial_id: int
    port: int
    websocket_path: str
