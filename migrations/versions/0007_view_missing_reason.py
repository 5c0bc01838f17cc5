"""Views: why a capture is missing

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-15

A capture session records a view it could not take (a frame the camera kept dropping, a pose out of reach) as a
view with status ``missing``; the reason gets a column of its own instead of riding in the review comment.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("views") as batch_op:
        batch_op.add_column(sa.Column("missing_reason", sa.String(500), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("views", table_kwargs={"sqlite_autoincrement": True}) as batch_op:
        batch_op.drop_column("missing_reason")
