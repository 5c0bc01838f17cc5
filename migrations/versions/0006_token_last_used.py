"""API tokens: when last used

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-15

Tokens already had an optional expiry (``expires_at``); listing them for revocation one by one wants to show when
each was last used, so that a forgotten or leaked one can be told apart.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("auth_tokens") as batch_op:
        batch_op.add_column(sa.Column("last_used_at", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("auth_tokens", table_kwargs={"sqlite_autoincrement": True}) as batch_op:
        batch_op.drop_column("last_used_at")
