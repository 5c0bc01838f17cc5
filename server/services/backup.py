"""Backups of the catalog: the database (SQLite or PostgreSQL) and the blob store, taken while the server runs, and
their restore into a new, empty database (``textpnp db backup DIR`` / ``textpnp db restore DIR``).

A backup folder holds::

    manifest.json         format version, database kind and revision, rows per table, blob count and bytes, ...
    database.sqlite3      SQLite: the online-backup copy (or database.pgdump: PostgreSQL's pg_dump, custom format)
    blobs.sha256          one line per blob, ``sha256sum -c`` reads it: "<digest>  blobs/ab/cd/<digest>"
    blobs/ab/cd/<digest>  the blob store's files, same layout (thumbnails under derived/ are left out: remade)

Consistency: the database is copied first, from one snapshot (:mod:`backup_sqlite`, :mod:`backup_pg`); the blobs
after it. Blobs are immutable and content-addressed, written before the row that names them commits, and nothing in
textpnp ever deletes one (``server.blobs`` has no delete; only its own temporary files are unlinked), so every blob
the snapshot references exists when the copy reaches it. Blobs newer than the snapshot come along too: unreferenced,
harmless. Each copied blob is read once and its sha256 checked against its name; the backup fails if a blob the
snapshot references is missing or damaged.

Everything is written into ``DIR.partial-XXXXXXXX`` beside ``DIR`` and renamed to ``DIR`` at the end: an interrupted
backup leaves no folder that looks complete.
"""

from __future__ import annotations

import json
import logging
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from sqlalchemy.exc import SQLAlchemyError

from server.blobs import BlobStore, atomic_write
from server.db import migrate
from server.services import backup_pg, backup_sqlite
from server.services.backup_blobs import (
    BLOB_LIST,
    Staging,
    blob_relpath,
    copy_verified,
    fsync_dir,
    read_blob_list,
    sha256_file,
    store_blobs,
)
from server.services.backup_db import (
    BackupError,
    CatalogState,
    Progress,
    backend,
    check_empty,
    check_restored,
    display_url,
    known_revisions,
)
from server.settings import Settings

log = logging.getLogger(__name__)

FORMAT = "textpnp-backup"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"

__all__ = ["BackupError", "BackupSummary", "Manifest", "RestoreSummary", "backup", "read_manifest", "restore"]


def _version() -> str:
    try:
        return version("textpnp")
    except PackageNotFoundError:  # a checkout that is not installed
        return "unknown"


def _no_progress(done: int, total: int, message: str) -> None:
    return None


# ---------- the manifest ----------


@dataclass(frozen=True)
class Manifest:
    """What a backup holds. ``database_bytes`` and ``blob_bytes`` in bytes; ``created_at`` UTC."""

    kind: str  # "sqlite" or "postgresql"
    revision: str
    tables: dict[str, int]
    database_file: str
    database_bytes: int
    database_sha256: str
    blob_count: int
    blob_bytes: int
    created_at: datetime
    textpnp_version: str
    server_version: str | None = None  # PostgreSQL's, e.g. "15.8"
    dump_tool_major: int | None = None  # the pg_dump that wrote the dump
    format_version: int = FORMAT_VERSION

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "format_version": self.format_version,
            "created_at": self.created_at.isoformat(),
            "textpnp_version": self.textpnp_version,
            "database": {
                "kind": self.kind,
                "alembic_revision": self.revision,
                "file": self.database_file,
                "bytes": self.database_bytes,
                "sha256": self.database_sha256,
                "server_version": self.server_version,
                "dump_tool_major": self.dump_tool_major,
            },
            "tables": self.tables,
            "blobs": {"count": self.blob_count, "bytes": self.blob_bytes, "list": BLOB_LIST},
        }

    @classmethod
    def from_json(cls, data: Any, where: str) -> Manifest:
        """A manifest from its JSON, or a :class:`BackupError` naming the field that is wrong."""

        def need(obj: Any, key: str, kind: type | tuple[type, ...], path: str) -> Any:
            if not isinstance(obj, dict) or key not in obj:
                raise BackupError(f"{where}: {path}{key} is missing")
            value = obj[key]
            if not isinstance(value, kind) or (isinstance(value, bool) and kind is int):
                raise BackupError(f"{where}: {path}{key} has the wrong type ({type(value).__name__})")
            return value

        if need(data, "format", str, "") != FORMAT:
            raise BackupError(f"{where}: not a textpnp backup manifest (format {data['format']!r:.40})")
        format_version = need(data, "format_version", int, "")
        if format_version > FORMAT_VERSION:
            raise BackupError(
                f"{where}: backup format {format_version} is newer than this textpnp reads ({FORMAT_VERSION})"
            )
        db = need(data, "database", dict, "")
        blobs = need(data, "blobs", dict, "")
        tables = need(data, "tables", dict, "")
        if not all(isinstance(k, str) and isinstance(v, int) for k, v in tables.items()):
            raise BackupError(f"{where}: tables must map table names to row counts")
        try:
            created_at = datetime.fromisoformat(need(data, "created_at", str, ""))
        except ValueError:
            raise BackupError(f"{where}: created_at is not an ISO date and time") from None
        kind = need(db, "kind", str, "database.")
        if kind not in ("sqlite", "postgresql"):
            raise BackupError(f"{where}: database.kind must be sqlite or postgresql, not {kind!r:.40}")
        file_name = need(db, "file", str, "database.")
        if Path(file_name).name != file_name or file_name in ("", ".", ".."):
            raise BackupError(f"{where}: database.file must be a file name in the backup folder")
        server_version, tool = db.get("server_version"), db.get("dump_tool_major")
        return cls(
            kind=kind,
            revision=need(db, "alembic_revision", str, "database."),
            tables=dict(tables),
            database_file=file_name,
            database_bytes=need(db, "bytes", int, "database."),
            database_sha256=need(db, "sha256", str, "database."),
            blob_count=need(blobs, "count", int, "blobs."),
            blob_bytes=need(blobs, "bytes", int, "blobs."),
            created_at=created_at,
            textpnp_version=str(data.get("textpnp_version", "unknown")),
            server_version=server_version if isinstance(server_version, str) else None,
            dump_tool_major=tool if isinstance(tool, int) else None,
            format_version=format_version,
        )


def read_manifest(directory: Path) -> Manifest:
    """The manifest of the backup in ``directory``, checked field by field."""
    path = directory / MANIFEST
    if not directory.is_dir():
        raise BackupError(f"{directory}: no such folder")
    if not path.is_file():
        raise BackupError(f"{directory}: no {MANIFEST}, so not a finished textpnp backup")
    try:
        data = json.loads(path.read_bytes())
    except (OSError, ValueError) as exc:
        raise BackupError(f"{path}: unreadable ({exc})") from None
    return Manifest.from_json(data, str(path))


# ---------- backup ----------


@dataclass(frozen=True)
class BackupSummary:
    directory: Path
    manifest: Manifest

    def line(self) -> str:
        m = self.manifest
        return (
            f"backup {self.directory}: {m.kind} database at revision {m.revision} "
            f"({sum(m.tables.values())} rows in {len(m.tables)} tables), {m.blob_count} blob(s), "
            f"{(m.database_bytes + m.blob_bytes) / 2**20:.1f} MiB"
        )


def _check_destination(directory: Path) -> None:
    if directory.exists() or directory.is_symlink():
        if not directory.is_dir():
            raise BackupError(f"{directory}: exists and is not a folder")
        if any(directory.iterdir()):
            raise BackupError(f"{directory}: exists and is not empty; back up into a new or empty folder")


def _snapshot(url: str, dest_dir: Path) -> tuple[str, CatalogState, str | None, int | None]:
    if backend(url) == "sqlite":
        return backup_sqlite.FILE_NAME, backup_sqlite.snapshot(url, dest_dir / backup_sqlite.FILE_NAME), None, None
    dumped = backup_pg.dump(url, dest_dir / backup_pg.FILE_NAME)
    return backup_pg.FILE_NAME, dumped.state, dumped.server_version, dumped.tool_major


def _database_error(url: str, exc: SQLAlchemyError) -> BackupError:
    """The one-line error for a database that cannot be reached or read."""
    detail = str(getattr(exc, "orig", None) or exc).strip().splitlines()
    return BackupError(f"database {display_url(url)}: {detail[0] if detail else type(exc).__name__}")


def backup(settings: Settings, directory: Path, progress: Progress | None = None) -> BackupSummary:
    """Back up the database and blob store of ``settings`` into the new (or empty) folder ``directory``, while the
    server may be writing to both. ``progress(done, total, message)`` counts bytes copied."""
    try:
        return _backup(settings, Path(directory), progress or _no_progress)
    except SQLAlchemyError as exc:
        raise _database_error(settings.resolved_database_url, exc) from None


def _backup(settings: Settings, directory: Path, progress: Progress) -> BackupSummary:
    url = settings.resolved_database_url
    kind = backend(url)
    _check_destination(directory)
    try:
        directory.parent.mkdir(parents=True, exist_ok=True)
        partial = Path(tempfile.mkdtemp(prefix=f"{directory.name}.partial-", dir=directory.parent))
    except OSError as exc:
        raise BackupError(f"{directory}: cannot write beside it ({exc})") from None
    try:
        progress(0, 0, "database")
        file_name, state, server_version, tool = _snapshot(url, partial)
        if state.revision is None:
            raise BackupError("the database has no textpnp schema (run `textpnp db upgrade`): nothing to back up")
        db_bytes = (partial / file_name).stat().st_size
        blobs = store_blobs(settings.resolved_blob_dir)
        total = db_bytes + sum(b.size for b in blobs)
        done = db_bytes
        progress(done, total, "blobs")
        copied: dict[str, int] = {}
        for blob in blobs:
            try:
                copied[blob.digest] = copy_verified(blob.path, partial / blob_relpath(blob.digest), blob.digest)
            except FileNotFoundError:
                log.warning("blob %s vanished while it was copied; the check below tells if it mattered", blob.path)
                continue
            done += blob.size
            progress(done, total, "blobs")
        missing = sorted(set(state.referenced) - set(copied))
        if missing:
            raise BackupError(
                f"the blob store {settings.resolved_blob_dir} lacks {len(missing)} blob(s) the database references, "
                f"e.g. {missing[0]} ({state.referenced[missing[0]]})"
            )
        atomic_write(partial / BLOB_LIST, "".join(f"{d}  {blob_relpath(d)}\n" for d in copied).encode())
        manifest = Manifest(
            kind=kind,
            revision=state.revision,
            tables=state.tables,
            database_file=file_name,
            database_bytes=db_bytes,
            database_sha256=sha256_file(partial / file_name),
            blob_count=len(copied),
            blob_bytes=sum(copied.values()),
            created_at=datetime.now(UTC),
            textpnp_version=_version(),
            server_version=server_version,
            dump_tool_major=tool,
        )
        atomic_write(partial / MANIFEST, json.dumps(manifest.to_json(), indent=2).encode() + b"\n")
        fsync_dir(partial)
        partial.replace(directory)  # onto an empty folder too; fails if it was filled meanwhile
        fsync_dir(directory.parent)
    except OSError as exc:
        shutil.rmtree(partial, ignore_errors=True)
        raise BackupError(f"{directory}: {exc}") from None
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    progress(total, total, "done")
    summary = BackupSummary(directory, manifest)
    log.debug("%s", summary.line())
    return summary


# ---------- restore ----------


@dataclass(frozen=True)
class RestoreSummary:
    directory: Path
    manifest: Manifest
    target: str  # the database URL, password masked
    revision: str  # the revision it is at now (head)

    def line(self) -> str:
        m = self.manifest
        migrated = f", migrated {m.revision} → {self.revision}" if self.revision != m.revision else ""
        return (
            f"restored {self.directory} into {self.target}: {sum(m.tables.values())} rows in {len(m.tables)} "
            f"tables at revision {m.revision}{migrated}, {m.blob_count} blob(s)"
        )


def _check_compatible(manifest: Manifest, kind: str, url: str, directory: Path) -> None:
    if manifest.kind != kind:
        names = {"sqlite": "SQLite", "postgresql": "PostgreSQL"}
        raise BackupError(
            f"{directory} holds a {names[manifest.kind]} backup but the database ({display_url(url)}) is "
            f"{names[kind]}: a {names[manifest.kind]} backup restores into {names[manifest.kind]} only"
        )
    if manifest.revision not in known_revisions():
        raise BackupError(
            f"{directory} is at revision {manifest.revision}, which this textpnp (head {migrate.head()}) does not "
            "know: restore it with the textpnp that made it, or a newer one"
        )


def _verify_file(path: Path, size: int, sha256: str) -> None:
    if not path.is_file():
        raise BackupError(f"{path}: missing from the backup")
    if path.stat().st_size != size or sha256_file(path) != sha256:
        raise BackupError(f"{path}: its size or sha256 differs from the manifest's (the file is damaged)")


def _staged_blobs(directory: Path, digests: list[str], staging: Staging) -> Iterator[int]:
    """Stage each listed blob of the backup (hash checked); yields the bytes of each."""
    for digest in digests:
        source = directory / blob_relpath(digest)
        if not source.is_file():
            raise BackupError(f"{source}: missing from the backup")
        yield staging.stage(source, digest)


def restore(settings: Settings, directory: Path, progress: Progress | None = None) -> RestoreSummary:
    """Restore the backup in ``directory`` into the empty database and the blob store of ``settings``, then
    migrate to head. Blob hashes are checked while they are copied, the database against the manifest (row counts,
    revision, referenced blobs) before it is put in place. A failure leaves database and blob store as they were.
    ``progress(done, total, message)`` counts bytes."""
    try:
        return _restore(settings, Path(directory), progress or _no_progress)
    except SQLAlchemyError as exc:
        raise _database_error(settings.resolved_database_url, exc) from None


def _restore(settings: Settings, directory: Path, progress: Progress) -> RestoreSummary:
    url = settings.resolved_database_url
    kind = backend(url)
    manifest = read_manifest(directory)
    _check_compatible(manifest, kind, url, directory)
    db_file = directory / manifest.database_file
    _verify_file(db_file, manifest.database_bytes, manifest.database_sha256)
    digests = read_blob_list(directory, manifest.blob_count)
    if kind == "sqlite":
        backup_sqlite.check_target(url)
    else:
        check_empty(url)
    total = manifest.blob_bytes + manifest.database_bytes
    done = 0
    progress(done, total, "blobs")
    staging = Staging(BlobStore(settings.resolved_blob_dir))
    try:
        for size in _staged_blobs(directory, digests, staging):
            done += size
            progress(done, total, "blobs")
        if done != manifest.blob_bytes:
            raise BackupError(f"{directory}: the blobs hold {done} bytes, the manifest says {manifest.blob_bytes}")
        progress(done, total, "database")
        restored = set(digests)

        def check(state: CatalogState) -> None:
            check_restored(state, manifest.revision, manifest.tables, restored)

        if kind == "sqlite":
            backup_sqlite.restore_database(db_file, url, check, staging.place)
        else:
            backup_pg.restore_database(
                db_file, url, manifest.dump_tool_major or 0, set(manifest.tables), check, staging.place
            )
    except OSError as exc:
        staging.undo()
        raise BackupError(f"restore of {directory}: {exc}") from None
    except BaseException:
        staging.undo()
        raise
    progress(total, total, "done")
    summary = RestoreSummary(directory, manifest, display_url(url), migrate.current(url) or "")
    log.debug("%s", summary.line())
    return summary
