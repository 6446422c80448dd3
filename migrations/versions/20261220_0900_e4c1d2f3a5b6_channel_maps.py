"""channel_maps: saved channel maps for recording uploads ({file column: channel}), per device
(a service token) or for the site

Revision ID: e4c1d2f3a5b6
Revises: b3e5f0a1c2d4
Create Date: 2026-12-20 09:00:00+00:00
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op
from sqlalchemy.dialects import postgresql

revision: str = "e4c1d2f3a5b6"
down_revision: str | None = "b3e5f0a1c2d4"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "channel_maps",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("scope", sa.String(length=8), nullable=False),
        sa.Column("device_id", sa.Integer(), nullable=True),
        sa.Column("mapping", sa.JSON().with_variant(postgresql.JSONB(astext_type=sa.Text()),
                                                    "postgresql"), nullable=False),
        sa.Column("created_by_id", sa.Integer(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint("scope IN ('device', 'site')", name=op.f("ck_channel_maps_scope")),
        sa.CheckConstraint("(scope = 'device' AND device_id IS NOT NULL) OR "
                           "(scope = 'site' AND device_id IS NULL)",
                           name=op.f("ck_channel_maps_device")),
        sa.ForeignKeyConstraint(["device_id"], ["service_tokens.id"],
                                name=op.f("fk_channel_maps_device_id_service_tokens"),
                                ondelete="CASCADE"),
        sa.ForeignKeyConstraint(["created_by_id"], ["users.id"],
                                name=op.f("fk_channel_maps_created_by_id_users"),
                                ondelete="SET NULL"),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_channel_maps")),
        sa.UniqueConstraint("name", name=op.f("uq_channel_maps_name")),
    )
    op.create_index(op.f("ix_channel_maps_device_id"), "channel_maps", ["device_id"],
                    unique=False)


def downgrade() -> None:
    op.drop_index(op.f("ix_channel_maps_device_id"), table_name="channel_maps")
    op.drop_table("channel_maps")
