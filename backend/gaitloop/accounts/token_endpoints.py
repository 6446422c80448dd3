"""Device service tokens (``/service-tokens``), admin only. A token is shown once."""

from __future__ import annotations

from fastapi import APIRouter, Depends
from sqlalchemy.orm import Session

from gaitloop.accounts import sign_in as auth_service
from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.accounts.sign_in_schemas import TokenCreatedOut, TokenIn, TokenOut
from gaitloop.db.models import ServiceToken
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, prefix="/service-tokens", tags=["service tokens"])
admin = require_roles("admin")


def _out(row: ServiceToken) -> TokenOut:
    return TokenOut(id=row.id, name=row.name, scope=row.scope, created_at=row.created_at,
                    revoked_at=row.revoked_at)


@router.get("", response_model=list[TokenOut], summary="List device tokens")
def list_tokens(_: Principal = Depends(admin), db: Session = Depends(get_db, scope="function")) -> list[TokenOut]:
    return [_out(r) for r in auth_service.list_service_tokens(db)]


@router.post("", response_model=TokenCreatedOut, status_code=201, summary="Create a device token")
def create_token(
    body: TokenIn, principal: Principal = Depends(admin), db: Session = Depends(get_db, scope="function")
) -> TokenCreatedOut:
    """Create a bearer token for a robot adapter (scope ``ingest``); the response is the only
    place the token ever appears."""
    row, raw = auth_service.create_service_token(db, body.name, principal, body.scope)
    return TokenCreatedOut(**_out(row).model_dump(), token=raw)


@router.delete("/{token_id}", response_model=TokenOut, summary="Revoke a device token")
def revoke_token(
    token_id: int, principal: Principal = Depends(admin), db: Session = Depends(get_db, scope="function")
) -> TokenOut:
    row = auth_service.revoke_service_token(db, token_id, principal)
    return _out(row)
