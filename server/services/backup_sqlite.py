"""SQLite side of backups: a snapshot through SQLite's online backup API, a restore through a temporary file.

The online backup copies every page in one step inside one read transaction on the live file: in WAL mode the
server's writers go on meanwhile (readers never block them), and the copy is the database exactly as it was when
that transaction began.
"""

from __future__ import annotations

import logging
import os
import secrets
import sqlite3
from collections.abc import Callable
from pathlib import Path

from sqlalchemy.engine import make_url

from server.db import migrate
from server.db.engine import SQLITE_BUSY_TIMEOUT_MS
from server.services.backup_blobs import fsync_dir
from server.services.backup_db import BackupError, CatalogState, check_empty, read_state

log = logging.getLogger(__name__)

FILE_NAME = "database.sqlite3"


def database_path(url: str) -> Path:
    """The file of the SQLite database at ``url``; in-memory databases cannot be backed up or restored into."""
    name = make_url(url).database
    if not name or name == ":memory:" or name.startswith("file:"):
        raise BackupError(f"database {url}: backups need a SQLite database file, not {name or 'memory'}")
    return Path(name)


def _url(path: Path) -> str:
    return f"sqlite:///{path.as_posix()}"


def _copy(source: sqlite3.Connection, dest: Path) -> None:
    """Copy ``source`` into a new file ``dest`` in one backup step, as a single rollback-journal file."""
    target = sqlite3.connect(dest)
    try:
        source.backup(target)  # pages=-1: one step, one read transaction on the source
        # the copied header says WAL when the source is; the backup is one self-contained file instead
        target.execute("PRAGMA journal_mode=DELETE")
    finally:
        target.close()


def snapshot(url: str, dest: Path) -> CatalogState:
    """Copy the live database at ``url`` into ``dest`` while it may be written; returns what the copy holds."""
    path = database_path(url)
    if not path.is_file():
        raise BackupError(f"database {path}: no such file")
    source = sqlite3.connect(path, timeout=SQLITE_BUSY_TIMEOUT_MS / 1000)
    try:
        _copy(source, dest)
    except sqlite3.Error as exc:
        raise BackupError(f"database {path}: {exc}") from None
    finally:
        source.close()
    return read_state(_url(dest))


def check_target(url: str) -> str | None:
    """The revision of the (empty) restore target, None when it has no tables or no file yet; else refused."""
    path = database_path(url)
    if not path.exists():
        return None
    try:
        return check_empty(url)
    except BackupError:
        raise
    except Exception as exc:  # a file that is no SQLite database, a locked one
        raise BackupError(f"database {path}: cannot read it as a SQLite database ({exc})") from None


def _remove(path: Path) -> None:
    for suffix in ("", "-journal", "-wal", "-shm"):
        Path(f"{path}{suffix}").unlink(missing_ok=True)


def restore_database(
    backup_file: Path,
    url: str,
    check: Callable[[CatalogState], None],
    before_commit: Callable[[], None],
) -> None:
    """Restore ``backup_file`` into the empty database at ``url``: copy it to a temporary file beside the target,
    check it (integrity, then ``check`` at the backup's revision), migrate it to head, call ``before_commit``, and
    only then put it in place: renamed onto a target that has no file yet, or copied into an existing empty one
    in one backup step (one write transaction, safe beside its WAL). A failure leaves the target as it was."""
    target = database_path(url)
    target.parent.mkdir(parents=True, exist_ok=True)
    existed = target.exists()
    temp = target.with_name(f".{target.name}.restore-{secrets.token_hex(4)}")
    try:
        source = sqlite3.connect(f"{backup_file.resolve().as_uri()}?mode=ro&immutable=1", uri=True)
        try:
            _copy(source, temp)
        finally:
            source.close()
        conn = sqlite3.connect(temp)
        try:
            verdict = conn.execute("PRAGMA quick_check").fetchone()
        finally:
            conn.close()
        if verdict is None or verdict[0] != "ok":
            raise BackupError(f"{backup_file}: the backed-up database is damaged ({verdict and verdict[0]})")
        check(read_state(_url(temp)))
        migrate.upgrade(_url(temp))
        before_commit()
        if existed:
            source = sqlite3.connect(temp)
            dest = sqlite3.connect(target, timeout=SQLITE_BUSY_TIMEOUT_MS / 1000)
            try:
                source.backup(dest)
            finally:
                source.close()
                dest.close()
        else:
            with temp.open("rb") as handle:
                os.fsync(handle.fileno())
            _remove(target)  # a -wal or -shm left without its database would be read as part of the new one
            temp.replace(target)
            fsync_dir(target.parent)
    except sqlite3.Error as exc:
        raise BackupError(f"database {target}: {exc}") from None
    finally:
        _remove(temp)
    log.debug("restored %s into %s", backup_file, target)
