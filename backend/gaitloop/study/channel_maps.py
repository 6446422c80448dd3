"""Saved channel maps for recording uploads: ``{file column: gaitloop channel}`` by name.

A map is saved for one device (``scope="device"``, the robot adapter's service token) or for the
site (``scope="site"``). An upload names it (``channel_map_name``); a map given with the upload
itself is applied on top of it. Targets are checked when the map is saved, as they are for a map
given with an upload (:func:`gaitloop.formats.recording_files.check_channel_map`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from gaitloop.db.models import ChannelMap, ServiceToken
from gaitloop.errors import DomainError
from gaitloop.formats.recording_files import UploadError, check_channel_map
from gaitloop.runtime.audit import Actor, record

__all__ = [
    "SCOPES",
    "ChannelMapError",
    "ChannelMapNotFound",
    "channel_map_by_name",
    "create_channel_map",
    "delete_channel_map",
    "device_map_name",
    "list_channel_maps",
    "merged_channel_map",
]

SCOPES = ("device", "site")
MAX_COLUMNS = 200


class ChannelMapError(DomainError):
    """A channel map that cannot be saved, deleted or used."""


class ChannelMapNotFound(ChannelMapError):
    """No saved channel map of that name or id (404)."""

    def __init__(self, message: str, field: str | None = "channel_map_name") -> None:
        super().__init__("not_found", message, field, status=404)


def _snapshot(row: ChannelMap) -> dict[str, Any]:
    return {"name": row.name, "scope": row.scope, "device_id": row.device_id,
            "mapping": dict(row.mapping)}


def list_channel_maps(db: Session, device_id: int | None = None) -> list[ChannelMap]:
    """Saved maps by name; with ``device_id`` only that device's maps and the site's."""
    query = select(ChannelMap).order_by(ChannelMap.name)
    if device_id is not None:
        query = query.where((ChannelMap.device_id == device_id) | (ChannelMap.scope == "site"))
    return list(db.scalars(query))


def channel_map_by_name(db: Session, name: str) -> dict[str, str]:
    """The mapping ``{file column: channel}`` of the saved map ``name``.

    Raises:
        ChannelMapNotFound (404) naming the map.
    """
    row = db.scalar(select(ChannelMap).where(ChannelMap.name == name))
    if row is None:
        raise ChannelMapNotFound(f"channel_map_name: no saved channel map named {name!r}")
    return dict(row.mapping)


def device_map_name(db: Session, device_id: int | None) -> str | None:
    """The name of the device's own saved map, used for its uploads that name none; None when it
    has none, or several (then each upload must name one)."""
    if device_id is None:
        return None
    names = list(db.scalars(select(ChannelMap.name).where(ChannelMap.scope == "device",
                                                          ChannelMap.device_id == device_id)))
    return names[0] if len(names) == 1 else None


def merged_channel_map(
    db: Session, name: str | None, mapping: Mapping[str, str] | None
) -> dict[str, str] | None:
    """The saved map ``name`` (if any) with the entries of ``mapping`` on top; None for neither."""
    if not name and not mapping:
        return None
    merged = channel_map_by_name(db, name) if name else {}
    merged.update(mapping or {})
    return merged


def create_channel_map(
    db: Session,
    actor: Actor,
    name: str,
    scope: str,
    mapping: Mapping[str, str],
    device_id: int | None = None,
) -> ChannelMap:
    """Save a channel map (audited as ``channel_map.create``).

    Args:
        name: unique, 1–64 characters.
        scope: ``device`` (then ``device_id`` is a service token's id) or ``site``.
        mapping: ``{file column: channel}``; targets are canonical channels or ``""`` (ignore).

    Raises:
        ChannelMapError: a bad name, scope, device or target (422), a taken name (409).
    """
    name = name.strip()
    if not 1 <= len(name) <= 64:
        raise ChannelMapError("invalid", "name: 1–64 characters", "name")
    if scope not in SCOPES:
        raise ChannelMapError("invalid", f"scope: {scope!r}; use device or site", "scope")
    if scope == "site" and device_id is not None:
        raise ChannelMapError("invalid", "device_id: a site map belongs to no device", "device_id")
    if scope == "device" and (device_id is None or db.get(ServiceToken, device_id) is None):
        raise ChannelMapError("invalid", f"device_id: {device_id!r} is not a device token",
                              "device_id")
    if not mapping or len(mapping) > MAX_COLUMNS:
        raise ChannelMapError("invalid", f"mapping: 1–{MAX_COLUMNS} columns", "mapping")
    try:
        check_channel_map(mapping)
    except UploadError as exc:
        raise ChannelMapError("invalid", str(exc), exc.field) from None
    if db.scalar(select(ChannelMap.id).where(ChannelMap.name == name)) is not None:
        raise ChannelMapError("conflict", f"name: a channel map named {name!r} exists", "name",
                              status=409)
    row = ChannelMap(name=name, scope=scope, device_id=device_id,
                     mapping={k.strip(): v.strip().lower() for k, v in mapping.items()},
                     created_by_id=actor.user_id)
    db.add(row)
    try:
        with db.begin_nested():
            db.flush()
    except IntegrityError:  # a concurrent save of the same name
        raise ChannelMapError("conflict", f"name: a channel map named {name!r} exists", "name",
                              status=409) from None
    record(db, actor, "channel_map.create", "channel_map", row.id, after=_snapshot(row))
    return row


def delete_channel_map(db: Session, actor: Actor, map_id: int) -> ChannelMap:
    """Delete a saved map (audited as ``channel_map.delete`` with the map as it was).

    Recordings already stored keep their SI channels; only later uploads lose the name.
    """
    row = db.get(ChannelMap, map_id)
    if row is None:
        raise ChannelMapNotFound(f"channel map {map_id} not found", "map_id")
    before = _snapshot(row)
    db.delete(row)
    db.flush()
    record(db, actor, "channel_map.delete", "channel_map", map_id, before=before)
    return row
