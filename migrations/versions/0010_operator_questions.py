"""Operator questions: a real cell's trial run asks its operator in the browser

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-24

Trials on a real cell (issue 19): the operator lays out each scene, confirms each place and says whether a failed
item still lies in the tote. With ``--confirm browser`` the runner asks these as rows here, and waits for the answer
someone gives on the trials page (``answer``, ``answered_at``, ``answered_by_id``).
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010"
down_revision: str | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "operator_questions",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("scene", sa.String(length=128), nullable=False),
        sa.Column("instance", sa.Integer(), nullable=True),
        sa.Column("text", sa.Text(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("answer", sa.Boolean(), nullable=True),
        sa.Column("answered_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("answered_by_id", sa.Integer(), nullable=True),
        sa.ForeignKeyConstraint(
            ["run_id"], ["trial_runs.id"], name=op.f("fk_operator_questions_run_id_trial_runs"), ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["answered_by_id"],
            ["users.id"],
            name=op.f("fk_operator_questions_answered_by_id_users"),
            ondelete="SET NULL",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_operator_questions")),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f("ix_operator_questions_run_id"), "operator_questions", ["run_id"])


def downgrade() -> None:
    op.drop_index(op.f("ix_operator_questions_run_id"), table_name="operator_questions")
    op.drop_table("operator_questions")
