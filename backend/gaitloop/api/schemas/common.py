"""Types shared by the schemas."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Literal

from pydantic import AfterValidator

from gaitloop.core.protocol import LIVE_STRATEGIES

__all__ = ["LiveStrategy", "UTCTime"]

LiveStrategy = Literal[LIVE_STRATEGIES]  # type: ignore[valid-type]
"""A strategy name a live trial may run (:data:`gaitloop.core.protocol.LIVE_STRATEGIES`)."""


def _utc(moment: datetime) -> datetime:
    """Times are stored in UTC; SQLite hands them back without a zone."""
    return moment.replace(tzinfo=UTC) if moment.tzinfo is None else moment.astimezone(UTC)


UTCTime = Annotated[datetime, AfterValidator(_utc)]
