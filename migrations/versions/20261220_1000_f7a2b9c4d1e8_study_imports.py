"""study_imports: manifest imports with their content digest (re-imports are no-ops), the
uploaded zip until its job ran, the summary and the problems

Revision ID: f7a2b9c4d1e8
Revises: e4c1d2f3a5b6
Create Date: 2026-12-20 10:00:00+00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "f7a2b9c4d1e8"
down_revision: str | None = "e4c1d2f3a5b6"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_JSON = sa.JSON().with_variant(postgresql.JSONB(astext_type=sa.Text()), "postgresql")


def upgrade() -> None:
    op.create_table(
        "study_imports",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("filename", sa.String(length=255), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("digest", sa.String(length=64), nullable=True),
        sa.Column("upload", sa.LargeBinary(), nullable=True),
        sa.Column("summary", _JSON, nullable=True),
        sa.Column("problems", _JSON, nullable=True),
        sa.Column("job_id", sa.Integer(), nullable=True),
        sa.Column("created_by_id", sa.Integer(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.CheckConstraint(
            "status IN ('queued', 'running', 'imported', 'unchanged', 'refused', 'failed')",
            name=op.f("ck_study_imports_status")),
        sa.ForeignKeyConstraint(["job_id"], ["jobs.id"], name=op.f("fk_study_imports_job_id_jobs"),
                                ondelete="SET NULL"),
        sa.ForeignKeyConstraint(["created_by_id"], ["users.id"],
                                name=op.f("fk_study_imports_created_by_id_users"),
                                ondelete="SET NULL"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_study_imports")),
        sa.UniqueConstraint("digest", name=op.f("uq_study_imports_digest")),
    )


def downgrade() -> None:
    op.drop_table("study_imports")
