"""User administration (``/users``), admin only."""

from __future__ import annotations

from fastapi import APIRouter, Depends
from sqlalchemy.orm import Session

from gaitloop.accounts import user_admin as user_service
from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.accounts.user_schemas import UserIn, UserOut, UserPatch
from gaitloop.db.models import User
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, prefix="/users", tags=["users"])
admin = require_roles("admin")


def _out(user: User) -> UserOut:
    return UserOut(id=user.id, username=user.username, display_name=user.display_name,
                   role=user.role, active=user.active, created_at=user.created_at)


@router.get("", response_model=list[UserOut], summary="List users")
def list_users(_: Principal = Depends(admin),
               db: Session = Depends(get_db, scope="function")) -> list[UserOut]:
    return [_out(u) for u in user_service.list_users(db)]


@router.post("", response_model=UserOut, status_code=201, summary="Create a user")
def create(body: UserIn, principal: Principal = Depends(admin),
           db: Session = Depends(get_db, scope="function")) -> UserOut:
    return _out(user_service.add_user(db, principal, username=body.username, role=body.role,
                                      password=body.password, display_name=body.display_name))


@router.patch("/{user_id}", response_model=UserOut, summary="Change role, active, name, password")
def patch(user_id: int, body: UserPatch, principal: Principal = Depends(admin),
          db: Session = Depends(get_db, scope="function")) -> UserOut:
    user = user_service.require_user(db, user_id)
    user_service.update_user(db, user, principal, **body.model_dump(exclude_unset=True))
    return _out(user)
