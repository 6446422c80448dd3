"""Types shared by the schemas."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, Field, Strict

from gaitloop.core.protocol import LIVE_STRATEGIES

__all__ = ["MAX_ID", "ErrorDetailOut", "ErrorOut", "LiveStrategy", "RatingValue", "RowId",
           "UTCTime"]

#: the largest row id: ids are ``Integer`` columns, 32-bit on PostgreSQL (SQLite's are 64-bit);
#: a larger id names no row, and a database would refuse to compare it (a 500 before)
MAX_ID = 2**31 - 1

LiveStrategy = Literal[LIVE_STRATEGIES]  # type: ignore[valid-type]
"""A strategy name a live trial may run (:data:`gaitloop.core.protocol.LIVE_STRATEGIES`)."""


RowId = Annotated[int, Field(ge=1, le=MAX_ID)]
"""The id of a row named in a request body (1 … :data:`MAX_ID`; a larger one is a 422)."""

RatingValue = Annotated[int, Strict(), Field(ge=1, le=3)]
"""A rating, 1–3: a JSON integer only (``true``, ``2.0`` and ``"2"`` are refused)."""


def _utc(moment: datetime) -> datetime:
    """Times are stored in UTC; SQLite hands them back without a zone."""
    return moment.replace(tzinfo=UTC) if moment.tzinfo is None else moment.astimezone(UTC)


UTCTime = Annotated[datetime, AfterValidator(_utc)]


class ErrorDetailOut(BaseModel):
    code: str = Field(description="machine-readable: invalid, not_found, conflict, csrf, … "
                                  "(docs/api.md lists them)")
    message: str = Field(description="for people; names the field, file, row or rule at fault")
    field: str | None = Field(description="the body key, parameter, column or channel at fault")


class ErrorOut(BaseModel):
    """Every error answer (4xx and 5xx); nothing was changed."""

    error: ErrorDetailOut
