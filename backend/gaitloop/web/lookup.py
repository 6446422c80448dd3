"""Small helpers shared by routers: 404 lookups and service errors → API errors."""

from __future__ import annotations

from typing import TypeVar

from sqlalchemy.orm import Session

from gaitloop.errors import ServiceError
from gaitloop.web.errors import APIError

__all__ = ["get_or_404", "service_error"]

T = TypeVar("T")
_CODES = {403: "forbidden", 404: "not_found", 409: "conflict", 413: "too_large"}


def get_or_404(db: Session, model: type[T], row_id: int, noun: str) -> T:
    """The row with primary key ``row_id`` or a 404 naming ``noun`` (e.g. ``subject``)."""
    row = db.get(model, row_id)
    if row is None:
        raise APIError(404, "not_found", f"{noun} {row_id} not found", f"{noun}_id")
    return row


def service_error(exc: ServiceError) -> APIError:
    """A service's refusal as an API error with the same status and field."""
    return APIError(exc.status, _CODES.get(exc.status, "invalid"), str(exc), exc.field)
