"""ids never reused

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-15

SQLite gives a deleted row's id to the next row unless the table is AUTOINCREMENT (then its largest id ever is
kept in sqlite_sequence). Ids reach clients, so every table is rebuilt AUTOINCREMENT, rows and ids kept.
PostgreSQL's sequences never hand an id out twice: nothing to do there.
"""

from collections.abc import Sequence

from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

# parents before children; the migration's connection has SQLite's foreign keys off (its default), so dropping a
# parent while rebuilding it cascades nothing
TABLES = (
    "users",
    "auth_tokens",
    "products",
    "datasets",
    "scenes",
    "scene_objects",
    "views",
    "labels",
    "label_revisions",
    "jobs",
    "prelabel_models",
)


def _rebuild(autoincrement: bool) -> None:
    bind = op.get_bind()
    if bind.dialect.name != "sqlite":
        return
    if bind.exec_driver_sql("PRAGMA foreign_keys").scalar():
        raise RuntimeError("rebuilding SQLite tables needs foreign keys off on the migration's connection")
    for table in TABLES:
        with op.batch_alter_table(table, recreate="always", table_kwargs={"sqlite_autoincrement": autoincrement}):
            pass


def upgrade() -> None:
    _rebuild(True)


def downgrade() -> None:
    _rebuild(False)
