"""Placement trials: runs and trials

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-16

The placement trials of the brand-name paper (issue 19): a run is one method (baseline or active) with one
perception (ground truth or the FCN, then its model) and seed on a benchmark dataset; a trial is one benchmark
object of that run, with its outcome per stage, the state machine's log, sensor traces, timings and key frames
(blob digests). The report (Table III) reads them back.

A unique constraint over a nullable column does not stop two rows that are NULL there, so runs without a model get
a partial unique index of their own (PostgreSQL and SQLite both have partial indexes).
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

NO_MODEL = sa.text("model_id IS NULL")


def _enum(name: str, *values: str) -> sa.Enum:
    return sa.Enum(*values, name=name, native_enum=False, create_constraint=True, length=32)


def upgrade() -> None:
    op.create_table(
        "trial_runs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("dataset_id", sa.Integer(), nullable=False),
        sa.Column("method", _enum("trial_method", "baseline", "active"), nullable=False),
        sa.Column("perception", sa.String(length=16), nullable=False),
        sa.Column("model_id", sa.Integer(), nullable=True),
        sa.Column("seed", sa.Integer(), nullable=False),
        sa.Column("cell", sa.JSON(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("created_by_id", sa.Integer(), nullable=True),
        sa.ForeignKeyConstraint(
            ["created_by_id"], ["users.id"], name=op.f("fk_trial_runs_created_by_id_users"), ondelete="SET NULL"
        ),
        sa.ForeignKeyConstraint(
            ["dataset_id"], ["datasets.id"], name=op.f("fk_trial_runs_dataset_id_datasets"), ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["model_id"],
            ["prelabel_models.id"],
            name=op.f("fk_trial_runs_model_id_prelabel_models"),
            ondelete="RESTRICT",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_trial_runs")),
        sa.UniqueConstraint(
            "dataset_id", "method", "perception", "model_id", "seed", name=op.f("uq_trial_runs_dataset_id")
        ),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f("ix_trial_runs_model_id"), "trial_runs", ["model_id"])
    op.create_index(
        "uq_trial_runs_without_model",
        "trial_runs",
        ["dataset_id", "method", "perception", "seed"],
        unique=True,
        sqlite_where=NO_MODEL,
        postgresql_where=NO_MODEL,
    )
    subsets = ("single-1", "duplicated-2", "multiple-2", "clutter-3", "clutter-5", "clutter-7")
    op.create_table(
        "trials",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("run_id", sa.Integer(), nullable=False),
        sa.Column("scene_id", sa.Integer(), nullable=False),
        sa.Column("instance", sa.Integer(), nullable=False),
        sa.Column("product_id", sa.Integer(), nullable=False),
        sa.Column("subset", _enum("subset", *subsets), nullable=False),
        sa.Column("brand_facing", _enum("brand_facing", "up", "down"), nullable=False),
        sa.Column("bin", sa.String(length=32), nullable=False),
        sa.Column("retry", sa.Boolean(), nullable=False),
        sa.Column("attempted", sa.Boolean(), nullable=False),
        sa.Column("outcomes", sa.JSON(), nullable=False),
        sa.Column("succeeded", sa.Boolean(), nullable=False),
        sa.Column("transitions", sa.JSON(), nullable=False),
        sa.Column("traces", sa.JSON(), nullable=False),
        sa.Column("seconds", sa.JSON(), nullable=False),
        sa.Column("sim_seconds", sa.Float(), nullable=False),
        sa.Column("final_T_world_obj", sa.JSON(), nullable=True),
        sa.Column("final_place", sa.String(length=32), nullable=True),
        sa.Column("failure", sa.Text(), nullable=True),
        sa.Column("keyframes", sa.JSON(), nullable=False),
        sa.Column("seed", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["product_id"], ["products.id"], name=op.f("fk_trials_product_id_products"), ondelete="RESTRICT"
        ),
        sa.ForeignKeyConstraint(
            ["run_id"], ["trial_runs.id"], name=op.f("fk_trials_run_id_trial_runs"), ondelete="CASCADE"
        ),
        sa.ForeignKeyConstraint(
            ["scene_id"], ["scenes.id"], name=op.f("fk_trials_scene_id_scenes"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_trials")),
        sa.UniqueConstraint("run_id", "scene_id", "instance", "retry", name=op.f("uq_trials_run_id")),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f("ix_trials_product_id"), "trials", ["product_id"])
    op.create_index(op.f("ix_trials_scene_id"), "trials", ["scene_id"])


def downgrade() -> None:
    op.drop_index(op.f("ix_trials_scene_id"), table_name="trials")
    op.drop_index(op.f("ix_trials_product_id"), table_name="trials")
    op.drop_table("trials")
    op.drop_index("uq_trial_runs_without_model", table_name="trial_runs")
    op.drop_index(op.f("ix_trial_runs_model_id"), table_name="trial_runs")
    op.drop_table("trial_runs")
