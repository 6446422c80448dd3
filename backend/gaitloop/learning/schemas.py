"""Schemas of model training and jobs."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from gaitloop.core.protocol import DEFAULT_STRATEGY
from gaitloop.web.schemas import LiveStrategy

__all__ = ["JobOut", "ModelOut", "TrainIn"]


class TrainIn(BaseModel):
    """Hyperparameters of eq. (5)–(7); omitted values take the documented defaults."""

    model_config = ConfigDict(extra="forbid")

    levels: Literal[2, 3] | None = Field(None, description="S: 3 ratings, or 2 (good/bad)")
    l1_quadratic: float | None = Field(None, ge=0, description="λ1 on ‖W‖₁")
    l1_linear: float | None = Field(None, ge=0, description="λ2 on ‖w‖₁")
    l1_steady: float | None = Field(None, ge=0, description="λ3 on ‖M‖₁")
    alpha: float | None = Field(None, gt=0, description="gain α of eq. (6)")
    beta: float | None = Field(None, ge=0, description="stopping threshold β")
    strategy: LiveStrategy = Field(
        DEFAULT_STRATEGY, description="the version's default strategy for new trials; forward (the "
        "default) also fits the forward model and its ensemble (needs ≥ 2 subjects)")
    forward: bool = Field(False, description="also fit the forward model and its ensemble for "
                          "a version whose default strategy is another one")
    sessions: list[int] | None = Field(None, description="data-collection sessions; all if omitted")


class JobOut(BaseModel):
    id: int
    kind: str
    status: str
    progress: float
    message: str
    result: dict[str, Any] | None = None
    error: str | None = None
    created_at: str | None = None
    started_at: str | None = None
    finished_at: str | None = None


class ModelOut(BaseModel):
    id: int
    version: int
    status: str
    active: bool
    strategy: str
    hyperparameters: dict[str, Any]
    metrics: dict[str, Any] | None = None
    training_snapshot: dict[str, Any]
    created_at: str | None = None
    activated_at: str | None = None
    error: str | None = None
    parameters: dict[str, Any] | None = None
