"""PostgreSQL side of backups: ``pg_dump --format=custom`` of an exported snapshot, ``pg_restore`` in one
transaction.

The backup opens a REPEATABLE READ transaction, exports its snapshot (``pg_export_snapshot()``) and hands it to
``pg_dump --snapshot``: the dump, the row counts and the blob references of the manifest all come from that one
snapshot while the server goes on writing. Passwords reach the tools through ``PGPASSWORD``, never their command
line.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import Connection, create_engine, inspect, pool, text
from sqlalchemy.engine import make_url

from server.db import migrate
from server.db.base import Base
from server.services.backup_db import ALEMBIC_TABLE, BackupError, CatalogState, catalog_state, display_url, read_state

log = logging.getLogger(__name__)

FILE_NAME = "database.pgdump"
# Where Debian and Ubuntu install each PostgreSQL version's tools; searched before PATH
PG_BIN_GLOBS: tuple[str, ...] = ("/usr/lib/postgresql/*/bin",)
TOOL_TIMEOUT_S = 24 * 3600.0
_VERSION = re.compile(r"\(PostgreSQL\)\s+(\d+)(?:\.(\d+))?")


@dataclass(frozen=True)
class Dumped:
    """A finished dump: what its snapshot holds, the server's version and the pg_dump major version that wrote it."""

    state: CatalogState
    server_version: str
    tool_major: int


def tool_major(binary: Path) -> int | None:
    """The major version ``binary --version`` reports, None when it does not run or says nothing we read."""
    try:
        done = subprocess.run([str(binary), "--version"], capture_output=True, text=True, timeout=30, check=False)
    except OSError:
        return None
    found = _VERSION.search(done.stdout)
    return int(found.group(1)) if done.returncode == 0 and found else None


def _folders(pattern: str) -> list[Path]:
    """The folders matching the glob ``pattern`` (absolute or relative), sorted."""
    path = Path(pattern)
    anchor = Path(path.anchor) if path.anchor else Path()
    return sorted(p for p in anchor.glob(str(path.relative_to(anchor))) if p.is_dir())


def find_tool(name: str, server_major: int, minimum_major: int | None = None, *, path: str | None = None) -> Path:
    """The ``name`` binary (pg_dump, pg_restore) for a server of major version ``server_major``: the one of that
    version if there is one, else the nearest newer; none older than ``minimum_major`` (default: the server's).
    Searched under :data:`PG_BIN_GLOBS`, then on ``path`` (default: PATH)."""
    minimum = server_major if minimum_major is None else minimum_major
    candidates: list[Path] = [folder / name for pattern in PG_BIN_GLOBS for folder in _folders(pattern)]
    on_path = shutil.which(name, path=path)
    if on_path:
        candidates.append(Path(on_path))
    found: list[tuple[int, Path]] = []
    for candidate in dict.fromkeys(candidates):
        if candidate.is_file() and os.access(candidate, os.X_OK):
            major = tool_major(candidate)
            if major is not None:
                found.append((major, candidate))
    where = " or ".join(["PATH", *PG_BIN_GLOBS])
    if not found:
        raise BackupError(
            f"{name} not found on {where}: install PostgreSQL's client tools (e.g. postgresql-client-{server_major})"
        )
    for major, candidate in found:
        if major == server_major and major >= minimum:
            return candidate
    newer = sorted((major, str(candidate)) for major, candidate in found if major >= max(server_major, minimum))
    if newer:
        return Path(newer[0][1])
    have = ", ".join(f"{candidate} ({major})" for major, candidate in found)
    raise BackupError(
        f"{name} {max(server_major, minimum)} or newer is needed and only {have} was found: "
        f"install postgresql-client-{max(server_major, minimum)}"
    )


def _quote(value: str) -> str:
    return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"


def libpq_target(url: str) -> tuple[str, dict[str, str]]:
    """A libpq connection string for the tools (no password in it) and their environment (PGPASSWORD)."""
    parsed = make_url(url)
    params: dict[str, str] = {}
    if parsed.host:
        params["host"] = parsed.host
    if parsed.port:
        params["port"] = str(parsed.port)
    if parsed.username:
        params["user"] = parsed.username
    if parsed.database:
        params["dbname"] = parsed.database
    for key, value in parsed.query.items():
        params[key] = value if isinstance(value, str) else value[-1]
    env = dict(os.environ)
    if parsed.password is not None:
        env["PGPASSWORD"] = str(parsed.password)
    return " ".join(f"{key}={_quote(value)}" for key, value in params.items()), env


def _server_version(conn: Connection) -> tuple[int, str]:
    number = int(conn.execute(text("SHOW server_version_num")).scalar_one())
    return number // 10000, str(conn.execute(text("SHOW server_version")).scalar_one()).split()[0]


def _run(tool: Path, args: list[str], url: str) -> None:
    conninfo, env = libpq_target(url)
    command = [str(tool), *args, "--no-password", f"--dbname={conninfo}"]
    log.debug("running %s", " ".join(command[:-1]))
    try:
        done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=TOOL_TIMEOUT_S, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise BackupError(f"{tool.name}: {exc}") from None
    if done.returncode != 0:
        lines = [line for line in done.stderr.strip().splitlines() if line.strip()]
        detail = lines[0] if lines else f"exit status {done.returncode}"
        raise BackupError(f"{tool.name} failed on {display_url(url)}: {detail}")


def dump(url: str, dest: Path) -> Dumped:
    """``pg_dump --format=custom`` of the database at ``url`` into ``dest``, from one exported snapshot."""
    engine = create_engine(url, poolclass=pool.NullPool)
    try:
        with engine.connect() as plain:
            server_major, server_version = _server_version(plain)
            plain.rollback()
        tool = find_tool("pg_dump", server_major)
        with (
            engine.connect().execution_options(isolation_level="REPEATABLE READ", postgresql_readonly=True) as conn,
            conn.begin(),
        ):
            snapshot_id = str(conn.execute(text("SELECT pg_export_snapshot()")).scalar_one())
            state = catalog_state(conn)
            # the snapshot stays importable while this transaction is open, i.e. until pg_dump is done
            _run(tool, ["--format=custom", f"--snapshot={snapshot_id}", f"--file={dest}"], url)
        major = tool_major(tool) or server_major
    finally:
        engine.dispose()
    log.debug("pg_dump %d of PostgreSQL %s: %d rows", major, server_version, state.rows)
    return Dumped(state, server_version, major)


def _drop_tables(url: str, names: set[str], *, only_if_empty: bool) -> None:
    """Drop those of textpnp's tables (``names`` and the models') that exist at ``url``, in one transaction; with
    ``only_if_empty``, locked first and refused if a row came in since the target was checked."""
    engine = create_engine(url, poolclass=pool.NullPool)
    try:
        with engine.connect() as conn, conn.begin():
            present = sorted(
                set(inspect(conn).get_table_names()) & (names | set(Base.metadata.tables) | {ALEMBIC_TABLE})
            )
            if not present:
                return
            quoted = ", ".join(f'"{name}"' for name in present)
            if only_if_empty:
                conn.execute(text(f"LOCK TABLE {quoted} IN ACCESS EXCLUSIVE MODE"))
                filled = [
                    name
                    for name in present
                    if name != ALEMBIC_TABLE and conn.scalar(text(f'SELECT EXISTS (SELECT 1 FROM "{name}")'))
                ]
                if filled:
                    raise BackupError(
                        f"database {display_url(url)} is no longer empty ({', '.join(filled[:5])} got rows): "
                        "stop what writes to it, and restore into a new database"
                    )
            conn.execute(text(f"DROP TABLE {quoted} CASCADE"))
    finally:
        engine.dispose()


def restore_database(
    dump_file: Path,
    url: str,
    dumped_by: int,
    tables: set[str],
    check: Callable[[CatalogState], None],
    before_commit: Callable[[], None],
) -> None:
    """Restore ``dump_file`` (written by pg_dump ``dumped_by``) into the empty database at ``url``: its empty
    textpnp tables are dropped first, ``before_commit`` is called, then ``pg_restore --single-transaction
    --exit-on-error`` (all or nothing), then ``check`` at the backup's revision and migrations to head. A failure
    after pg_restore committed drops what it made (``tables``, the backup's, and textpnp's), so the target is left
    holding nothing."""
    engine = create_engine(url, poolclass=pool.NullPool)
    try:
        with engine.connect() as conn:
            server_major, _ = _server_version(conn)
    finally:
        engine.dispose()
    tool = find_tool("pg_restore", server_major, dumped_by)
    # the target was checked to hold no rows: an empty schema at any known revision, dropped for the dump's own
    _drop_tables(url, tables, only_if_empty=True)
    before_commit()
    _run(tool, ["--single-transaction", "--exit-on-error", "--no-owner", str(dump_file)], url)
    try:
        check(read_state(url))
        migrate.upgrade(url)
    except BaseException:
        _drop_tables(url, tables, only_if_empty=False)
        raise
    log.debug("restored %s into %s", dump_file, display_url(url))
