"""The demo: one account per role and a simulated study with a trained, active model."""

from __future__ import annotations

import secrets

from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.accounts.users import create_user
from gaitloop.config import AppSettings
from gaitloop.db.models import ROLES, User

__all__ = ["DEMO_USERS", "ensure_demo_accounts"]

DEMO_USERS: tuple[tuple[str, str, str], ...] = (
    ("therapist", "therapist", "Demo therapist"),
    ("clinician", "clinician", "Demo clinician"),
    ("researcher", "researcher", "Demo researcher"),
    ("admin", "admin", "Demo admin"),
)
assert {r for _, r, _ in DEMO_USERS} == set(ROLES)


def ensure_demo_accounts(session: Session, settings: AppSettings) -> list[tuple[str, str, str]]:
    """Create the missing demo accounts; returns (username, role, password) of those created."""
    created: list[tuple[str, str, str]] = []
    fixed = settings.demo_password.get_secret_value() if settings.demo_password else None
    for username, role, display in DEMO_USERS:
        if session.scalar(select(User.id).where(User.username == username)) is not None:
            continue
        password = fixed or secrets.token_urlsafe(9)
        create_user(
            session, username=username, role=role, password=password,
            display_name=display, actor="demo",
        )
        created.append((username, role, password))
    return created
