"""Small helpers shared by routers: 404 lookups."""

from __future__ import annotations

from typing import TypeVar

from sqlalchemy.orm import Session

from gaitloop.errors import DomainError

__all__ = ["get_or_404"]

T = TypeVar("T")


def get_or_404(db: Session, model: type[T], row_id: int, noun: str) -> T:
    """The row with primary key ``row_id`` or a 404 naming ``noun`` (e.g. ``subject``)."""
    row = db.get(model, row_id)
    if row is None:
        raise DomainError("not_found", f"{noun} {row_id} not found", f"{noun}_id", status=404)
    return row
