"""trial_steps.measured_features: the step's measured features, kept so that a recommendation
can wait for the walk's ratings (and be computed by any app process)

Revision ID: b3e5f0a1c2d4
Revises: add195ec3040
Create Date: 2026-12-19 21:00:00+00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "b3e5f0a1c2d4"
down_revision: str | None = "add195ec3040"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("trial_steps") as batch:
        batch.add_column(sa.Column(
            "measured_features",
            sa.JSON().with_variant(postgresql.JSONB(astext_type=sa.Text()), "postgresql"),
            nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("trial_steps") as batch:
        batch.drop_column("measured_features")
