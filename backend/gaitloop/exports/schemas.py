"""Request bodies of the study routes (responses are the documented JSON of gaitloop.exports.study_tables)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from gaitloop.web.schemas import RowId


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
