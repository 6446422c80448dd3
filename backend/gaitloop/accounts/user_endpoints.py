"""User administration (``/users``), admin only."""

from __future__ import annotations

from fastapi import APIRouter, Depends
from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.accounts import user_admin as user_service
from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.accounts.user_schemas import UserIn, UserOut, UserPatch
from gaitloop.accounts.users import AccountError, create_user
from gaitloop.db.models import User
from gaitloop.web.deps import get_db
from gaitloop.web.errors import APIError
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, prefix="/users", tags=["users"])
admin = require_roles("admin")


def _out(user: User) -> UserOut:
    return UserOut(id=user.id, username=user.username, display_name=user.display_name,
                   role=user.role, active=user.active, created_at=user.created_at)


def _invalid(exc: AccountError) -> APIError:
    return APIError(exc.status, "conflict" if exc.status == 409 else "invalid", str(exc),
                    exc.field)


@router.get("", response_model=list[UserOut], summary="List users")
def list_users(_: Principal = Depends(admin), db: Session = Depends(get_db, scope="function")) -> list[UserOut]:
    return [_out(u) for u in db.scalars(select(User).order_by(User.username))]


@router.post("", response_model=UserOut, status_code=201, summary="Create a user")
def create(body: UserIn, principal: Principal = Depends(admin),
           db: Session = Depends(get_db, scope="function")) -> UserOut:
    try:
        info = create_user(db, username=body.username, role=body.role, password=body.password,
                           display_name=body.display_name, actor=principal.username,
                           actor_id=principal.user_id)
    except AccountError as exc:
        raise _invalid(exc) from None
    user = db.get(User, info.id)
    assert user is not None
    return _out(user)


@router.patch("/{user_id}", response_model=UserOut, summary="Change role, active, name, password")
def patch(user_id: int, body: UserPatch, principal: Principal = Depends(admin),
          db: Session = Depends(get_db, scope="function")) -> UserOut:
    user = user_service.get_user(db, user_id)
    if user is None:
        raise APIError(404, "not_found", f"user {user_id} not found", "user_id")
    try:
        user_service.update_user(db, user, principal, **body.model_dump(exclude_unset=True))
    except AccountError as exc:
        raise _invalid(exc) from None
    return _out(user)
