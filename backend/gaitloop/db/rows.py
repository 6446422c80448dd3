"""Rows that must exist: a foreign key, a lock or the caller's own check guarantees them.

``session.get`` answers ``None`` for a missing row; where a missing row can only mean a broken
invariant (a trial's session, a step's condition), :func:`existing` says so instead of an
``AttributeError`` on ``None`` somewhere later. Lookups of ids a client sent are 404 answers
(:mod:`gaitloop.web.lookup`), not this.
"""

from __future__ import annotations

from typing import Any, TypeVar

from sqlalchemy.orm import Session

__all__ = ["existing"]

RowT = TypeVar("RowT")


def existing(session: Session, model: type[RowT], key: Any) -> RowT:
    """The row of ``model`` with primary key ``key``; LookupError if there is none."""
    row = session.get(model, key)
    if row is None:
        raise LookupError(f"{model.__name__} {key!r} does not exist")
    return row
