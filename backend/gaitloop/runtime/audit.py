"""The audit trail: one row per state change — who, what, when, before → after.

Services call :func:`record` inside the request's unit of work, so an audit entry is committed
together with the change it describes, or not at all.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import date, datetime
from enum import Enum
from typing import Any, Protocol

from sqlalchemy import insert
from sqlalchemy.orm import Session

from gaitloop.db.models import AuditEntry

__all__ = ["SYSTEM", "Actor", "Change", "NamedActor", "jsonable", "record", "record_many"]


class Actor(Protocol):
    """Anything that acts: the API's ``Principal`` satisfies this protocol."""

    @property
    def user_id(self) -> int | None: ...

    @property
    def username(self) -> str: ...

    @property
    def kind(self) -> str: ...


SYSTEM = "system"


@dataclass(frozen=True)
class NamedActor:
    """An :class:`Actor` that is no signed-in account, e.g. the command line (``"cli"``)."""

    username: str
    user_id: int | None = None
    kind: str = "user"

#: One state change for :func:`record_many`: (action, entity, entity_id, before, after).
Change = tuple[str, str, "int | str | None", Any, Any]


def jsonable(value: Any) -> Any:
    """A JSON-serialisable copy of ``value`` (datetimes as ISO strings, NaN as None)."""
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Enum):
        return jsonable(value.value)
    if isinstance(value, (datetime, date)):
        return value.isoformat()
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, Sequence) and not isinstance(value, (bytes, bytearray)):
        return [jsonable(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return jsonable(value.tolist())
    return str(value)


def _actor_fields(actor: Actor | str) -> tuple[int | None, str]:
    if isinstance(actor, str):
        return None, actor[:96]
    name = actor.username if actor.kind == "user" else f"device:{actor.username}"
    return actor.user_id, name[:96]


def record(
    session: Session,
    actor: Actor | str,
    action: str,
    entity: str,
    entity_id: int | str | None,
    before: Any = None,
    after: Any = None,
) -> AuditEntry:
    """Add one audit entry to ``session`` (flushed with the change; committed with it).

    Args:
        session: the unit of work of the change.
        actor: a principal (user or device) or a plain actor name such as ``"system"``.
        action: dotted verb, e.g. ``subject.update`` or ``rating.correct``.
        entity: table-level noun, e.g. ``subject``.
        entity_id: the row's id (stored as text).
        before, after: JSON-serialisable snapshots of what changed (secrets never belong here).
    """
    user_id, name = _actor_fields(actor)
    entry = AuditEntry(
        user_id=user_id,
        actor=name,
        action=action,
        entity=entity,
        entity_id=None if entity_id is None else str(entity_id),
        before=jsonable(before),
        after=jsonable(after),
    )
    session.add(entry)
    return entry


_INSERT = insert(AuditEntry.__table__)


def record_many(session: Session, actor: Actor | str, changes: Sequence[Change]) -> None:
    """Write audit entries for ``changes`` by one actor with one INSERT in ``session``'s
    transaction (no ORM objects: for hot paths that write their change with Core too).

    The entries are the same as :func:`record` would add, in the given order; committed (or
    rolled back) with the change they describe.
    """
    if not changes:
        return
    user_id, name = _actor_fields(actor)
    session.connection().execute(_INSERT, [
        {"user_id": user_id, "actor": name, "action": action, "entity": entity,
         "entity_id": None if entity_id is None else str(entity_id),
         "before": jsonable(before), "after": jsonable(after)}
        for action, entity, entity_id, before, after in changes])
