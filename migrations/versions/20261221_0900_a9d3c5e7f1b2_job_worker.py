"""jobs.worker: which worker process runs a job ("host:pid:start"), so that a job whose worker
died can be told from one that is still running (the stalled-job sweep)

Revision ID: a9d3c5e7f1b2
Revises: f7a2b9c4d1e8
Create Date: 2026-12-21 09:00:00+00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "a9d3c5e7f1b2"
down_revision: str | None = "f7a2b9c4d1e8"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("worker", sa.String(length=128), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("worker")
