"""What backups read from a database on either backend: its revision, row counts, the blobs it references, and
whether it is empty enough to restore into (``server.services.backup`` puts these together)."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Connection, create_engine, func, inspect, pool, select, table, text
from sqlalchemy.engine import make_url

from server.blobs import is_digest
from server.db import migrate
from server.db.base import Base
from server.services.errors import ServiceError

ALEMBIC_TABLE = "alembic_version"

# Every column that names blobs: (table, column, holds a JSON object whose values are digests). A blob column added
# to the models belongs here too, or backups stop checking that its blobs came along.
BLOB_REFERENCES: tuple[tuple[str, str, bool], ...] = (
    ("views", "colour_blob", False),
    ("views", "depth_blob", False),
    ("products", "textures", True),
    ("prelabel_models", "checkpoint_blob", False),
    ("trials", "keyframes", True),
)

Progress = Callable[[int, int, str], None]


class BackupError(ServiceError):
    """A backup or restore that cannot be done; nothing was written (or what was written is gone again)."""


@dataclass(frozen=True)
class CatalogState:
    """A database as one snapshot sees it: Alembic revision (None: not migrated), rows per table (without
    ``alembic_version``), and the blobs it references, digest → the ``table.column`` that names it first."""

    revision: str | None
    tables: dict[str, int]
    referenced: dict[str, str]

    @property
    def rows(self) -> int:
        return sum(self.tables.values())


def display_url(url: str) -> str:
    """``url`` with its password masked, for messages."""
    return make_url(url).render_as_string(hide_password=True)


def backend(url: str) -> str:
    """``sqlite`` or ``postgresql``; a clear error for any other database."""
    name = make_url(url).get_backend_name()
    if name not in ("sqlite", "postgresql"):
        raise BackupError(f"database {display_url(url)}: backups support SQLite and PostgreSQL, not {name}")
    return name


def known_revisions() -> set[str]:
    """Every revision of this textpnp's migration scripts."""
    scripts = ScriptDirectory.from_config(migrate.alembic_config("sqlite://"))
    return {script.revision for script in scripts.walk_revisions()}


def table_counts(conn: Connection) -> dict[str, int]:
    """Rows per table, by name, in the connection's snapshot (``alembic_version`` left out)."""
    names = sorted(set(inspect(conn).get_table_names()) - {ALEMBIC_TABLE})
    return {name: int(conn.scalar(select(func.count()).select_from(table(name))) or 0) for name in names}


def _digests(value: Any, is_json: bool) -> list[str]:
    if value is None:
        return []
    if not is_json:
        return [str(value)]
    parsed = json.loads(value) if isinstance(value, str | bytes) else value
    return [str(v) for v in parsed.values()] if isinstance(parsed, dict) else []


def referenced_digests(conn: Connection) -> dict[str, str]:
    """The blobs the connection's snapshot references, digest → ``table.column`` (only the columns that exist at
    the database's revision are read)."""
    inspector = inspect(conn)
    tables = set(inspector.get_table_names())
    found: dict[str, str] = {}
    for table_name, column, is_json in BLOB_REFERENCES:
        if table_name not in tables or column not in {c["name"] for c in inspector.get_columns(table_name)}:
            continue
        rows = conn.execute(text(f'SELECT "{column}" FROM "{table_name}" WHERE "{column}" IS NOT NULL'))
        for (value,) in rows:
            for digest in _digests(value, is_json):
                found.setdefault(digest, f"{table_name}.{column}")
    bad = [d for d in found if not is_digest(d)]
    if bad:
        raise BackupError(f"{found[bad[0]]} names {bad[0]!r:.80}, which is not a blob digest")
    return found


def catalog_state(conn: Connection) -> CatalogState:
    """The revision, row counts and referenced blobs of the connection's snapshot (one transaction)."""
    return CatalogState(
        revision=MigrationContext.configure(conn).get_current_revision(),
        tables=table_counts(conn),
        referenced=referenced_digests(conn),
    )


def read_state(url: str) -> CatalogState:
    """:func:`catalog_state` of the database at ``url`` in one transaction."""
    engine = create_engine(url, poolclass=pool.NullPool)
    try:
        with engine.connect() as conn, conn.begin():
            return catalog_state(conn)
    finally:
        engine.dispose()


def _holdings(counts: dict[str, int]) -> str:
    held = [f"{n} {name}" for name, n in sorted(counts.items(), key=lambda item: (-item[1], item[0])) if n]
    return ", ".join(held[:6]) + (f" and {len(held) - 6} more table(s)" if len(held) > 6 else "")


def check_empty(url: str) -> str | None:
    """The revision of the restore target at ``url`` (None: no tables at all), if it is empty: no row in any
    table, only textpnp's tables, at a revision this textpnp knows. Anything else is refused, naming what it holds:
    a restore never overwrites or merges into data (point TEXTPNP_DATABASE_URL at a new database instead)."""
    where = display_url(url)
    engine = create_engine(url, poolclass=pool.NullPool)
    try:
        with engine.connect() as conn, conn.begin():
            names = set(inspect(conn).get_table_names())
            if not names:
                return None
            if ALEMBIC_TABLE not in names:
                raise BackupError(
                    f"database {where} holds tables ({', '.join(sorted(names)[:5])}) but no {ALEMBIC_TABLE}: "
                    "not a textpnp database; restore into a new, empty one"
                )
            foreign = sorted(names - set(Base.metadata.tables) - {ALEMBIC_TABLE})
            if foreign:
                raise BackupError(
                    f"database {where} holds tables textpnp does not know ({', '.join(foreign[:5])}); "
                    "restore into a new, empty database"
                )
            revision = MigrationContext.configure(conn).get_current_revision()
            if revision is not None and revision not in known_revisions():
                raise BackupError(
                    f"database {where} is at revision {revision}, which this textpnp does not know; "
                    "restore into a new, empty database"
                )
            counts = table_counts(conn)
    finally:
        engine.dispose()
    if any(counts.values()):
        raise BackupError(
            f"database {where} is not empty (it holds {_holdings(counts)}): a restore needs an empty database; "
            "point TEXTPNP_DATABASE_URL at a new one"
        )
    return revision


def check_restored(state: CatalogState, revision: str, tables: dict[str, int], blobs: set[str]) -> None:
    """Refuse a restored database that is not what the backup's manifest describes: its revision, every table's
    row count, and every blob it references among the restored ``blobs``."""
    if state.revision != revision:
        raise BackupError(f"the restored database is at revision {state.revision}, the manifest says {revision}")
    if state.tables != tables:
        diff = sorted(
            f"{name} {state.tables.get(name, 0)} (manifest {tables.get(name, 0)})"
            for name in set(state.tables) | set(tables)
            if state.tables.get(name) != tables.get(name)
        )
        raise BackupError(f"the restored database's row counts differ from the manifest: {', '.join(diff[:5])}")
    missing = sorted(set(state.referenced) - blobs)
    if missing:
        raise BackupError(
            f"the restored database references {len(missing)} blob(s) the backup lacks, "
            f"e.g. {missing[0]} ({state.referenced[missing[0]]})"
        )
