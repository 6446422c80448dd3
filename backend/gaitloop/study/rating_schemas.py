"""Schemas of per-phase ratings."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator

from gaitloop.web.schemas import RatingValue, UTCTime

__all__ = ["ConditionRatingsOut", "RatingOut", "RatingsIn", "RatingsOut"]


class RatingsIn(BaseModel):
    """Either one rating ``{phase, value}`` or several at once ``{ratings: {phase: value}}``
    (atomic: all are stored or none)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"phase": "HS", "value": 3}, {"ratings": {"HS": 3, "MS": 2, "TO": 3, "MSW": 1}}]})

    phase: str | None = Field(None, description="HS | MS | TO | MSW")
    value: RatingValue | None = Field(
        None, description="1 (safe, not physiological) … 3 (physiological)")
    ratings: dict[str, RatingValue] | None = None

    @model_validator(mode="after")
    def _one_form(self) -> RatingsIn:
        single = self.phase is not None or self.value is not None
        if single and self.ratings is not None:
            raise ValueError("give either phase and value, or ratings, not both")
        if self.ratings is None and (self.phase is None or self.value is None):
            raise ValueError("give phase and value (or ratings: {phase: value})")
        if self.ratings is not None and not self.ratings:
            raise ValueError("ratings must not be empty")
        return self

    def as_mapping(self) -> dict[str, int]:
        if self.ratings is not None:
            return dict(self.ratings)
        assert self.phase is not None and self.value is not None
        return {self.phase: self.value}


class RatingOut(BaseModel):
    id: int
    condition_id: int
    rater_id: int
    rater: str
    phase: str
    value: int
    version: int
    created_at: UTCTime
    updated_at: UTCTime


class RatingsOut(BaseModel):
    condition_id: int
    ratings: list[RatingOut]


class ConditionRatingsOut(BaseModel):
    condition_id: int
    complete: bool = Field(description="the caller has rated all four phases")
    blinded: bool = Field(description="others' ratings are hidden until the caller is complete")
    mine: list[RatingOut]
    others: list[RatingOut] | None
