"""Saved channel maps for recording uploads (``/channel-maps``): researchers and admins save and
delete them; everyone who uploads may list them (the upload form offers them by name)."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Query
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.db.models import ChannelMap
from gaitloop.study import channel_maps as service
from gaitloop.study.recording_schemas import ChannelMapIn, ChannelMapOut
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, prefix="/channel-maps", tags=["recordings"])
editor = require_roles("researcher", "admin")
lister = require_roles("therapist", "clinician", "admin", "device", read=True)


def _out(row: ChannelMap) -> ChannelMapOut:
    return ChannelMapOut(id=row.id, name=row.name, scope=row.scope, device_id=row.device_id,
                         mapping=dict(row.mapping), created_at=row.created_at)


@router.get("", response_model=list[ChannelMapOut], summary="List saved channel maps")
def list_maps(
    device_id: int | None = Query(None, description="only this device's maps and the site's"),
    _: Principal = Depends(lister),
    db: Session = Depends(get_db, scope="function"),
) -> list[ChannelMapOut]:
    return [_out(r) for r in service.list_channel_maps(db, device_id)]


@router.post("", response_model=ChannelMapOut, status_code=201, summary="Save a channel map")
def create_map(
    body: ChannelMapIn,
    principal: Principal = Depends(editor),
    db: Session = Depends(get_db, scope="function"),
) -> ChannelMapOut:
    """Targets are gaitloop channels (or ``""`` to ignore a column); an unknown or repeated
    target is a 422 naming the column."""
    row = service.create_channel_map(db, principal, body.name, body.scope, body.mapping,
                                     body.device_id)
    return _out(row)


@router.delete("/{map_id}", response_model=ChannelMapOut, summary="Delete a saved channel map")
def delete_map(
    map_id: int,
    principal: Principal = Depends(editor),
    db: Session = Depends(get_db, scope="function"),
) -> ChannelMapOut:
    row = service.delete_channel_map(db, principal, map_id)
    return _out(row)
