"""Jobs: claimed by job workers, with heartbeats

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-23

Jobs leave the API process (issue 20): the API enqueues a job, a job worker (``textpnp worker``, or the server's
own in-process worker on SQLite) claims it and sends heartbeats while it runs. ``worker`` names the claimant
(host:pid:name), ``heartbeat_at`` is its last sign of life, ``attempts`` counts claims (a job resumed after its
worker died is claimed again), ``started_at`` is the first claim. The index serves the claim query (oldest queued
job first) and the search for running jobs whose heartbeat stopped.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch_op:
        batch_op.add_column(sa.Column("worker", sa.String(200), nullable=True))
        batch_op.add_column(sa.Column("heartbeat_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column("started_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column("attempts", sa.Integer(), nullable=False, server_default="0"))
    op.create_index("ix_jobs_status_id", "jobs", ["status", "id"])


def downgrade() -> None:
    op.drop_index("ix_jobs_status_id", table_name="jobs")
    with op.batch_alter_table("jobs", table_kwargs={"sqlite_autoincrement": True}) as batch_op:
        batch_op.drop_column("attempts")
        batch_op.drop_column("started_at")
        batch_op.drop_column("heartbeat_at")
        batch_op.drop_column("worker")
