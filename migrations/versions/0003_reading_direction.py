"""brand-name reading direction

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-15

Brand-name labels get ``reading_deg``, the direction in which the text reads (degrees in (-180, 180],
counter-clockwise from the image's +x axis with y up), and ``reading_guessed``. Existing brand names had only a
long side: their reading is guessed from it (the long-side angle) and flagged, so nothing changes for them until
someone confirms or turns it.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("labels") as batch:
        batch.add_column(sa.Column("reading_deg", sa.Float(), nullable=True))
        batch.add_column(sa.Column("reading_guessed", sa.Boolean(), nullable=False, server_default=sa.false()))
    labels = sa.table(
        "labels",
        sa.column("kind", sa.String),
        sa.column("angle_deg", sa.Float),
        sa.column("visible_fraction", sa.Float),
        sa.column("meets_criterion", sa.Boolean),
        sa.column("reading_deg", sa.Float),
        sa.column("reading_guessed", sa.Boolean),
    )
    visible = labels.c.visible_fraction
    op.execute(
        labels.update()
        .where(labels.c.kind == "brandname")
        .values(
            reading_deg=labels.c.angle_deg,
            reading_guessed=sa.true(),
            # labeling.criteria for the guess: |reading| <= 45 and at least half visible
            meets_criterion=sa.and_(sa.func.abs(labels.c.angle_deg) <= 45.0, sa.or_(visible.is_(None), visible >= 0.5)),
        )
    )
    # the criterion is a brand-name rule: other kinds have none to fail
    op.execute(labels.update().where(labels.c.kind != "brandname").values(meets_criterion=sa.true()))
    op.create_index("ix_labels_reading_guessed", "labels", ["reading_guessed"])


def downgrade() -> None:
    op.drop_index("ix_labels_reading_guessed", table_name="labels")
    with op.batch_alter_table("labels") as batch:
        batch.drop_column("reading_guessed")
        batch.drop_column("reading_deg")
