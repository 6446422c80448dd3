"""users.person_number: the stable pseudonymous person code (P01 = 1) of every account, assigned
once and kept, so exports and reports made on different days can be joined

Existing accounts are numbered as the exports numbered them until now (the people who rated,
answered or operated, in user-id order), then every other account in id order.

Revision ID: b7e2f4a6c8d0
Revises: a9d3c5e7f1b2
Create Date: 2026-12-21 10:00:00+00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "b7e2f4a6c8d0"
down_revision: str | None = "a9d3c5e7f1b2"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    # a plain ADD COLUMN and a unique index: a batch table rebuild of users would fail on SQLite
    # with foreign keys on (every table refers to users)
    op.add_column("users", sa.Column("person_number", sa.Integer(), nullable=True))
    op.create_index(op.f("ix_users_person_number"), "users", ["person_number"], unique=True)
    conn = op.get_bind()
    participants: set[int] = set()
    for query in ("SELECT DISTINCT rater_id FROM ratings",
                  "SELECT DISTINCT response_user_id FROM trial_steps",
                  "SELECT DISTINCT operator_id FROM sessions"):
        participants |= {r[0] for r in conn.execute(sa.text(query)) if r[0] is not None}
    everyone = [r[0] for r in conn.execute(sa.text("SELECT id FROM users ORDER BY id"))]
    order = sorted(participants & set(everyone)) + [u for u in everyone if u not in participants]
    for n, uid in enumerate(order, start=1):
        conn.execute(sa.text("UPDATE users SET person_number = :n WHERE id = :id"),
                     {"n": n, "id": uid})


def downgrade() -> None:
    op.drop_index(op.f("ix_users_person_number"), table_name="users")
    with op.batch_alter_table("users") as batch:
        batch.drop_column("person_number")
