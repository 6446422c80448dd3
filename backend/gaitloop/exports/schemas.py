"""Request and response bodies of the study routes: Table VII, agreement, inter-rater agreement,
replay, evaluation and export jobs. The tables' inner figures are documented with their builders
(:mod:`gaitloop.exports.study_tables`, :mod:`gaitloop.trials.replay`); here are their shapes."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from gaitloop.learning.schemas import JobOut
from gaitloop.web.schemas import RowId

__all__ = [
    "AgreementGroupOut",
    "AgreementOut",
    "EvaluateIn",
    "ExportIn",
    "ExportJobOut",
    "ExportOut",
    "InterraterOut",
    "ReplayIn",
    "ReplayOut",
    "StudyFilterOut",
    "Table7Out",
]


class EvaluateIn(BaseModel):
    model_config = ConfigDict(extra="forbid", protected_namespaces=())

    model_id: RowId | None = Field(None, description="model version id (default: the active one)")
    splits: int = Field(20, ge=2, le=1000, description="random 80/20 splits K (paper: 500)")
    seed: int = Field(0, ge=0)
    levels: list[int] = Field(default_factory=lambda: [3, 2],
                              description="rating scales S to evaluate (3 and/or 2)")
    workers: int = Field(1, ge=1, le=32)
    sessions: list[int] | None = Field(None, description="override the model's training sessions")


class ReplayIn(BaseModel):
    model_config = ConfigDict(extra="forbid", protected_namespaces=())

    model_id: RowId = Field(..., description="the model version to replay")
    strategy: str | None = Field(None, description="default: the version's strategy")
    trial_ids: list[RowId] | None = None
    subject: list[str] | None = None
    kind: str | None = None
    date_from: str | None = None
    date_to: str | None = None
    include_steps: bool = True


class ExportIn(BaseModel):
    """What to export: the format, whether signal files go in, and the study filter of
    ``GET /study/export``."""

    model_config = ConfigDict(extra="forbid")

    format: Literal["zip", "json"] = "zip"
    signals: bool = Field(True, description="include per-condition signal files (zip only)")
    date_from: str | None = Field(None, description="sessions started on/after (ISO date)")
    date_to: str | None = Field(None, description="sessions started on/before (ISO date)")
    kind: str | None = Field(None, description="data_collection | closed_loop")
    subject: list[str] | None = Field(None, description="subject codes")


class ExportJobOut(JobOut):
    export_id: int


class StudyFilterOut(BaseModel):
    """The study filter applied (ISO date-times in UTC; empty ``subjects``: all)."""

    date_from: str | None
    date_to: str | None
    kind: str | None
    subjects: list[str]


class ExportOut(BaseModel):
    id: int
    status: str = Field(description="queued | running | failed | ready | expired")
    format: str
    signals: bool
    filter: dict[str, Any]
    filename: str
    media_type: str
    sha256: str | None
    size_bytes: int | None
    n_signals: int | None
    created_by_id: int | None
    created_by: str | None
    created_at: str
    ready_at: str | None
    expires_at: str
    job: JobOut | None
    download: str | None = Field(description="the download's path once ready")


class Table7Out(BaseModel):
    """Paper Table VII from the logged trials: ``all`` trials and per strategy."""

    n_trials: int
    skipped: int = Field(description="trials left out: none of their steps was rated")
    filter: StudyFilterOut
    bodies: dict[str, Any] = Field(description="per subject code: height and weight")
    all: dict[str, Any] | None = Field(description="per subject and overall; null: no trials")
    strategies: dict[str, dict[str, Any]] = Field(description="the same per strategy")


class AgreementGroupOut(BaseModel):
    """✓/✗/? counts (and ``no_response``): overall, per responder and per recommended setting."""

    overall: dict[str, int]
    by_therapist: dict[str, dict[str, int]]
    by_setting: dict[str, dict[str, int]]


class AgreementOut(BaseModel):
    n_trials: int
    filter: StudyFilterOut
    all: AgreementGroupOut
    strategies: dict[str, AgreementGroupOut]


class InterraterOut(BaseModel):
    """Per phase and pooled: exact agreement, weighted κ per pair, ordinal α (bootstrap CIs)."""

    raters: list[str] = Field(description="rater codes")
    n_conditions: int = Field(description="conditions rated by two raters or more")
    phases: dict[str, dict[str, Any]]
    pooled: dict[str, Any] | None = Field(description="null: fewer than two raters")
    filter: StudyFilterOut


class ReplayOut(BaseModel):
    """What another model version would have recommended at each logged step."""

    model_config = ConfigDict(protected_namespaces=())

    model: dict[str, int] = Field(description="{id, version}")
    strategy: str
    n_steps: int
    n_trials: int
    same: int = Field(description="steps where the replay recommends what was logged")
    same_pct: float | None
    would_stop: int
    by_response: dict[str, dict[str, Any]] = Field(description="per answer: n, same, same_pct")
    by_trial: dict[str, dict[str, int]] = Field(description="per trial id: n, same")
    steps: list[dict[str, Any]] = Field(description="each step: logged and replayed (if asked)")
    filter: StudyFilterOut
