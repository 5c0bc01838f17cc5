"""Backups and restores of the catalog on SQLite and PostgreSQL: a backup taken while a writer keeps changing labels
and views restores, into a new database and blob store, exactly the catalog of one moment of that writer (every row
of every table column for column, every blob by sha256); and every way to get it wrong is refused, changing nothing.

The helpers here (:func:`empty_target`, :func:`table_rows`, :func:`seed_catalog`) also serve the CLI tests.
"""

from __future__ import annotations

import hashlib
import json
import threading
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import create_engine, inspect, pool, select, text
from sqlalchemy.engine import make_url

from labeling.vocabulary import Environment, LabelKind
from server.blobs import BlobStore
from server.db import migrate
from server.db.base import Base
from server.db.engine import Database
from server.db.enums import DatasetKind
from server.db.models import Label, User, View
from server.schemas.datasets import DatasetCreate
from server.schemas.labels import LabelCreate, LabelUpdate
from server.schemas.scenes import SceneCreate
from server.schemas.views import Intrinsics, ViewMeta
from server.services import backup_pg
from server.services.backup import MANIFEST, BackupError, backup, read_manifest, restore
from server.services.backup_blobs import BLOB_LIST, store_blobs
from server.services.datasets import create_dataset
from server.services.labels import create_label, delete_label, update_label
from server.services.scenes import create_scene
from server.services.views import create_view
from server.settings import Settings
from tests.conftest import _pg_admin_engine, _pg_url, depth_bytes, png_bytes

Rows = dict[str, list[dict[str, Any]]]


# ---------- helpers ----------


@contextmanager
def empty_target(db_url: str, root: Path) -> Iterator[str]:
    """The URL of a new, empty database on ``db_url``'s backend: a SQLite file not made yet under ``root``, or a
    PostgreSQL database created for the block (and dropped after)."""
    if make_url(db_url).get_backend_name() == "sqlite":
        yield f"sqlite:///{root / 'restored.db'}"
        return
    name = f"textpnp_r_{uuid.uuid4().hex[:10]}"
    engine = _pg_admin_engine()
    with engine.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    try:
        yield _pg_url(name)
    finally:
        with engine.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        engine.dispose()


def table_rows(url: str) -> Rows:
    """Every row of every table of the models, ordered by primary key, as column → value."""
    engine = create_engine(url, poolclass=pool.NullPool)
    try:
        with engine.connect() as conn, conn.begin():
            return {
                name: [dict(row._mapping) for row in conn.execute(select(t).order_by(*t.primary_key.columns))]
                for name, t in sorted(Base.metadata.tables.items())
            }
    finally:
        engine.dispose()


def table_names(url: str) -> set[str]:
    engine = create_engine(url, poolclass=pool.NullPool)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def blob_files(root: Path) -> dict[str, str]:
    """Every file under ``root``, relative path → sha256."""
    if not root.exists():
        return {}
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@dataclass(frozen=True)
class Seeded:
    scene_id: int
    product_id: int
    view_ids: list[int]


def square(x: float, y: float, side: float = 10.0) -> list[list[list[float]]]:
    return [[[x, y], [x + side, y], [x + side, y + side], [x, y + side]]]


def add_view(database: Database, blobs: BlobStore, scene_id: int, index: int) -> int:
    meta = ViewMeta(scene_id=scene_id, index=index, intrinsics=Intrinsics(fx=60, fy=60, cx=32, cy=24))
    with database.write_session() as session:
        return create_view(session, blobs, meta, png_bytes(seed=1000 + index), depth_bytes(mm=500 + index)).id


def seed_catalog(database: Database, blobs: BlobStore, user: User, product_id: int, views: int = 3) -> Seeded:
    """A dataset with one scene, ``views`` views (colour and a second image each) and two labels per view, one
    of them edited once: rows in every catalog table and a history with creates and updates."""
    with database.write_session() as session:
        dataset = create_dataset(session, DatasetCreate(name="kept", kind=DatasetKind.real_train))
        scene = create_scene(session, SceneCreate(dataset_id=dataset.id, name="s1", environment=Environment.real))
        scene_id = scene.id
    view_ids = [add_view(database, blobs, scene_id, i) for i in range(views)]
    for view_id in view_ids:
        with database.write_session() as session:
            first, _ = create_label(
                session,
                LabelCreate(view_id=view_id, kind=LabelKind.object, product_id=product_id, polygon=square(5, 5)),
                user,
            )
            create_label(session, LabelCreate(view_id=view_id, kind=LabelKind.barcode, polygon=square(30, 20, 8)), user)
        with database.write_session() as session:
            update_label(session, first.id, LabelUpdate(revision=first.revision, polygon=square(6, 6, 12)), user)
    return Seeded(scene_id, product_id, view_ids)


class Writer(threading.Thread):
    """Keeps writing through the services, one transaction per step (new views with new blobs, new labels, edits,
    deletions), and records every table's rows after each commit: ``states[k]`` is the catalog after step k."""

    def __init__(self, database: Database, blobs: BlobStore, user: User, seeded: Seeded) -> None:
        super().__init__(daemon=True)
        self.database, self.blobs, self.user, self.seeded = database, blobs, user, seeded
        self.states: list[Rows] = [table_rows(database.url)]
        self.stop = threading.Event()
        self.error: BaseException | None = None

    def step(self, n: int) -> None:
        db, user = self.database, self.user
        if n % 5 == 0:
            self.seeded.view_ids.append(add_view(db, self.blobs, self.seeded.scene_id, 100 + n))
            return
        with db.write_session() as session:
            labels = list(session.scalars(select(Label).order_by(Label.id)))
            if n % 5 in (1, 2) or not labels:
                view_id = self.seeded.view_ids[n % len(self.seeded.view_ids)]
                data = LabelCreate(view_id=view_id, kind=LabelKind.object, polygon=square(n % 40, n % 30, 5))
                create_label(session, data, user)
            elif n % 5 == 3:
                label = labels[n % len(labels)]
                update_label(session, label.id, LabelUpdate(revision=label.revision, polygon=square(1, 2, 3 + n)), user)
            else:
                delete_label(session, labels[n % len(labels)].id, user)

    def run(self) -> None:
        n = 0
        try:
            while not self.stop.is_set():
                self.step(n)
                self.states.append(table_rows(self.database.url))
                n += 1
        except BaseException as exc:  # the test reports it
            self.error = exc

    def wait_for(self, steps: int, timeout_s: float = 60.0) -> None:
        """Block until ``steps`` steps are recorded."""
        import time

        deadline = time.monotonic() + timeout_s
        while len(self.states) <= steps:
            assert self.error is None, self.error
            assert time.monotonic() < deadline, f"the writer made {len(self.states) - 1} of {steps} steps"
            time.sleep(0.01)


@pytest.fixture
def user(admin_user: User) -> User:
    return admin_user


@pytest.fixture
def product_id(database: Database, products: list[str]) -> int:
    from server.db.models import Product

    with database.read_session() as session:
        return int(session.scalars(select(Product.id).where(Product.slug == "aurora")).one())


@pytest.fixture
def seeded(database: Database, blobs: BlobStore, user: User, product_id: int) -> Seeded:
    return seed_catalog(database, blobs, user, product_id)


@pytest.fixture
def target(db_url: str, tmp_path: Path) -> Iterator[Settings]:
    """Settings of an empty database on the source's backend with a blob store of its own (not made yet)."""
    with empty_target(db_url, tmp_path) as url:
        yield Settings(data_dir=tmp_path / "restored", database_url=url)


# ---------- the round trip under writes ----------


def test_backup_while_writing_restores_one_moment_exactly(
    settings: Settings, database: Database, blobs: BlobStore, user: User, seeded: Seeded, target: Settings
) -> None:
    writer = Writer(database, blobs, user, seeded)
    writer.start()
    try:
        writer.wait_for(10)
        started = len(writer.states)
        calls: list[tuple[int, int, str]] = []

        def progress(done: int, total: int, message: str) -> None:
            if message == "blobs" and not calls[1:]:
                # the database is copied, the blobs not yet: five more steps, one a view with new blobs
                writer.wait_for(len(writer.states) + 5)
            calls.append((done, total, message))

        summary = backup(settings, settings.data_dir.parent / "backup", progress)
        finished = len(writer.states)
        writer.wait_for(finished + 5)  # and the writer went on after it
    finally:
        writer.stop.set()
        writer.join(timeout=60)
    assert writer.error is None, writer.error
    manifest = read_manifest(summary.directory)
    assert manifest == summary.manifest and manifest.revision == migrate.head()
    assert calls[-1][0] == calls[-1][1] > 0 and all(d <= t for d, t, _ in calls[1:])

    restored_summary = restore(target, summary.directory)
    assert restored_summary.revision == migrate.head()
    restored = table_rows(target.resolved_database_url)

    # one moment of the writer, column for column: the state after step k, for a k while the backup ran
    moments = [k for k, state in enumerate(writer.states) if state == restored]
    assert moments, "the restored catalog is no state the source ever had"
    assert started - 1 <= moments[-1] <= finished - 5
    assert moments[-1] < len(writer.states) - 1
    assert {name: len(rows) for name, rows in restored.items()} == manifest.tables
    view_ids = {v["id"] for v in restored["views"]}
    assert all(label["view_id"] in view_ids for label in restored["labels"])
    assert {r["label_id"] for r in restored["label_revisions"]} >= {label["id"] for label in restored["labels"]}
    assert any(r["action"] == "delete" for r in restored["label_revisions"])  # deletions and their history too

    # every blob of the backup, by sha256, in the new store; every one the catalog names among them
    source_store = blob_files(settings.resolved_blob_dir)
    restored_store = blob_files(target.resolved_blob_dir)
    listed = (summary.directory / BLOB_LIST).read_text().split()
    assert len(restored_store) == manifest.blob_count == len(listed) // 2
    assert all(path.rsplit("/", 1)[1] == digest for path, digest in restored_store.items())
    assert restored_store.items() <= source_store.items()
    named = {d for v in restored["views"] for d in (v["colour_blob"], v["depth_blob"]) if d}
    assert named <= set(restored_store.values())
    # blobs written after the snapshot may come along too, unreferenced: harmless, and whether any were depends on
    # how the writer's thread and the backup interleaved, so it is not asserted
    assert sum(p.stat().st_size for p in target.resolved_blob_dir.rglob("*") if p.is_file()) == manifest.blob_bytes

    # the restored database serves on: a new label gets an id never handed out before
    restored_db = Database(target.resolved_database_url)
    try:
        with restored_db.write_session() as session:
            label, _ = create_label(
                session, LabelCreate(view_id=min(view_ids), kind=LabelKind.object, polygon=square(1, 1)), user
            )
        history_ids = [r["label_id"] for r in restored["label_revisions"]]
        assert label.id > max(history_ids)
    finally:
        restored_db.dispose()


def test_older_backup_restores_into_a_migrated_empty_database_and_is_migrated(
    settings: Settings, database: Database, blobs: BlobStore, seeded: Seeded, target: Settings
) -> None:
    before = table_rows(settings.resolved_database_url)
    migrate.downgrade(settings.resolved_database_url, "-1")
    older = migrate.current(settings.resolved_database_url)
    assert older is not None and older != migrate.head()
    summary = backup(settings, settings.data_dir.parent / "backup")
    assert summary.manifest.revision == older
    migrate.upgrade(target.resolved_database_url)  # `textpnp db upgrade` on the new database: migrated, no users
    done = restore(target, summary.directory)
    assert done.revision == migrate.head() and f"migrated {older} → {migrate.head()}" in done.line()
    assert migrate.current(target.resolved_database_url) == migrate.head()
    restored = table_rows(target.resolved_database_url)
    assert {name: rows for name, rows in restored.items() if name in ("views", "labels", "label_revisions")} == {
        name: rows for name, rows in before.items() if name in ("views", "labels", "label_revisions")
    }


# ---------- refused, and nothing changed ----------


def test_backup_refuses_a_folder_that_is_not_empty(settings: Settings, seeded: Seeded, tmp_path: Path) -> None:
    folder = tmp_path / "taken"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(BackupError, match=rf"^{folder}: exists and is not empty"):
        backup(settings, folder)
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert backup(settings, empty).directory == empty and (empty / MANIFEST).is_file()
    assert not list(tmp_path.glob("*.partial-*"))


def test_interrupted_backup_leaves_no_folder(
    settings: Settings, seeded: Seeded, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from server.services import backup as backup_module
    from server.services.backup_blobs import copy_verified as real

    copied: list[str] = []

    def fail_after_two(source: Path, dest: Path, digest: str) -> int:
        if len(copied) == 2:
            raise KeyboardInterrupt
        copied.append(digest)
        return real(source, dest, digest)

    monkeypatch.setattr(backup_module, "copy_verified", fail_after_two)
    with pytest.raises(KeyboardInterrupt):
        backup(settings, tmp_path / "backup")
    assert not (tmp_path / "backup").exists()
    assert not list(tmp_path.glob("backup*"))


def test_backup_refuses_a_damaged_or_missing_blob(
    settings: Settings, database: Database, seeded: Seeded, tmp_path: Path
) -> None:
    with database.read_session() as session:
        view = session.get_one(View, seeded.view_ids[0])
    store = BlobStore(settings.resolved_blob_dir)
    assert view.colour_blob is not None and view.depth_blob is not None
    colour = store.path(view.colour_blob)
    colour.write_bytes(colour.read_bytes()[:-1] + b"\x00")
    with pytest.raises(BackupError, match=rf"blob {colour}: .* not {view.colour_blob} \(the file is damaged\)"):
        backup(settings, tmp_path / "backup")
    assert not list(tmp_path.glob("backup*"))
    colour.unlink()
    with pytest.raises(BackupError, match=rf"lacks 1 blob\(s\) .*e\.g\. {view.colour_blob} \(views\.colour_blob\)"):
        backup(settings, tmp_path / "backup")
    assert not list(tmp_path.glob("backup*"))


def test_restore_refuses_a_database_that_is_not_empty(
    settings: Settings, seeded: Seeded, tmp_path: Path, db_url: str
) -> None:
    summary = backup(settings, tmp_path / "backup")
    before, store = table_rows(db_url), blob_files(settings.resolved_blob_dir)
    with pytest.raises(BackupError, match=r"is not empty \(it holds .*4 users.*\): a restore needs an empty database"):
        restore(settings, summary.directory)
    assert table_rows(db_url) == before and blob_files(settings.resolved_blob_dir) == store


def test_restore_refuses_a_database_with_foreign_tables(
    settings: Settings, seeded: Seeded, tmp_path: Path, target: Settings
) -> None:
    summary = backup(settings, tmp_path / "backup")
    engine = create_engine(target.resolved_database_url, poolclass=pool.NullPool)
    with engine.begin() as conn:
        conn.execute(text("CREATE TABLE notes (id INTEGER PRIMARY KEY)"))
    engine.dispose()
    with pytest.raises(BackupError, match=r"holds tables \(notes\) but no alembic_version: not a textpnp database"):
        restore(target, summary.directory)
    assert table_names(target.resolved_database_url) == {"notes"}


def test_restore_refuses_a_tampered_blob_and_leaves_nothing(
    settings: Settings, seeded: Seeded, tmp_path: Path, target: Settings
) -> None:
    summary = backup(settings, tmp_path / "backup")
    listed = (summary.directory / BLOB_LIST).read_text().splitlines()
    digest, _, rel = listed[len(listed) // 2].partition("  ")
    damaged = summary.directory / rel
    data = bytearray(damaged.read_bytes())
    data[len(data) // 2] ^= 0xFF
    damaged.write_bytes(bytes(data))
    with pytest.raises(BackupError, match=rf"blob {damaged}: its content's sha256 is \w+, not {digest}"):
        restore(target, summary.directory)
    assert blob_files(target.resolved_blob_dir) == {}  # nothing staged, nothing placed
    url = target.resolved_database_url
    if make_url(url).get_backend_name() == "sqlite":
        assert not Path(str(make_url(url).database)).exists()
    else:
        assert table_names(url) == set()


def test_restore_refuses_a_damaged_database_file(
    settings: Settings, seeded: Seeded, tmp_path: Path, target: Settings
) -> None:
    summary = backup(settings, tmp_path / "backup")
    db_file = summary.directory / summary.manifest.database_file
    data = bytearray(db_file.read_bytes())
    data[-100] ^= 0x01
    db_file.write_bytes(bytes(data))
    with pytest.raises(BackupError, match=rf"{db_file}: its size or sha256 differs from the manifest's"):
        restore(target, summary.directory)
    assert blob_files(target.resolved_blob_dir) == {}


def test_restore_refuses_a_backup_of_the_other_database_kind(
    settings: Settings, seeded: Seeded, tmp_path: Path, target: Settings
) -> None:
    summary = backup(settings, tmp_path / "backup")
    path = summary.directory / MANIFEST
    data = json.loads(path.read_text())
    mine = data["database"]["kind"]
    other = {"sqlite": "postgresql", "postgresql": "sqlite"}[mine]
    data["database"]["kind"] = other
    path.write_text(json.dumps(data))
    names = {"sqlite": "SQLite", "postgresql": "PostgreSQL"}
    with pytest.raises(
        BackupError,
        match=rf"holds a {names[other]} backup but the database \(.*\) is {names[mine]}: "
        rf"a {names[other]} backup restores into {names[other]} only",
    ):
        restore(target, summary.directory)
    assert blob_files(target.resolved_blob_dir) == {}


def test_restore_whose_rows_disagree_with_the_manifest_leaves_nothing(
    settings: Settings, seeded: Seeded, tmp_path: Path, target: Settings
) -> None:
    """The database is checked against the manifest before it counts as restored (on PostgreSQL after
    pg_restore committed: what it made is dropped again)."""
    summary = backup(settings, tmp_path / "backup")
    path = summary.directory / MANIFEST
    data = json.loads(path.read_text())
    data["tables"]["labels"] += 1
    path.write_text(json.dumps(data))
    labels = summary.manifest.tables["labels"]
    with pytest.raises(BackupError, match=rf"row counts differ from the manifest: labels {labels} \(manifest"):
        restore(target, summary.directory)
    assert blob_files(target.resolved_blob_dir) == {}
    url = target.resolved_database_url
    if make_url(url).get_backend_name() == "sqlite":
        assert not Path(str(make_url(url).database)).exists()
        assert not list(Path(str(make_url(url).database)).parent.glob(".restored.db.restore-*"))
    else:
        assert table_names(url) == set()


@pytest.mark.sqlite_only  # reading the manifest does not depend on the database
def test_restore_refuses_what_is_no_finished_backup(settings: Settings, tmp_path: Path) -> None:
    with pytest.raises(BackupError, match=rf"^{tmp_path}: no manifest.json, so not a finished textpnp backup$"):
        restore(settings, tmp_path)
    (tmp_path / MANIFEST).write_text(json.dumps({"format": "textpnp-backup", "format_version": 9}))
    with pytest.raises(BackupError, match=r"backup format 9 is newer than this textpnp reads \(1\)"):
        restore(settings, tmp_path)
    (tmp_path / MANIFEST).write_text(json.dumps({"format": "textpnp-backup", "format_version": 1, "database": {}}))
    with pytest.raises(BackupError, match=r"manifest.json: blobs is missing"):
        restore(settings, tmp_path)


# ---------- PostgreSQL's tools ----------


def test_missing_pg_dump_is_refused_naming_it(
    settings: Settings, db_url: str, seeded: Seeded, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if make_url(db_url).get_backend_name() != "postgresql":
        pytest.skip("pg_dump is PostgreSQL's")
    monkeypatch.setattr(backup_pg, "PG_BIN_GLOBS", ())
    monkeypatch.setenv("PATH", str(tmp_path / "no-tools"))
    with pytest.raises(BackupError, match=r"^pg_dump not found on PATH: install PostgreSQL's client tools"):
        backup(settings, tmp_path / "backup")
    assert not list(tmp_path.glob("backup*"))


def _fake_tool(folder: Path, name: str, version: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(f"#!/bin/sh\necho '{name} (PostgreSQL) {version}'\n")
    path.chmod(0o755)
    return path


def test_unreachable_database_is_one_line(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path, database_url="postgresql+psycopg://nobody:pw@127.0.0.1:1/none")
    with pytest.raises(BackupError, match=r"^database postgresql\+psycopg://nobody:\*\*\*@127.0.0.1:1/none: .+"):
        backup(settings, tmp_path / "backup")
    assert not list(tmp_path.glob("backup*"))


def test_find_tool_prefers_the_servers_major_version(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    v13 = _fake_tool(tmp_path / "lib" / "13" / "bin", "pg_dump", "13.9")
    v16 = _fake_tool(tmp_path / "lib" / "16" / "bin", "pg_dump", "16.2 (Debian 16.2-1)")
    v15 = _fake_tool(tmp_path / "path", "pg_dump", "15.6")
    _fake_tool(tmp_path / "path", "pg_restore", "15.6")
    monkeypatch.setattr(backup_pg, "PG_BIN_GLOBS", (str(tmp_path / "lib" / "*" / "bin"),))
    path = str(tmp_path / "path")
    assert backup_pg.find_tool("pg_dump", 15, path=path) == v15
    assert backup_pg.find_tool("pg_dump", 13, path=path) == v13
    assert backup_pg.find_tool("pg_dump", 14, path=path) == v15  # the nearest newer one
    assert backup_pg.find_tool("pg_dump", 13, 16, path=path) == v16  # never older than the dump's writer
    with pytest.raises(BackupError, match=r"^pg_dump 17 or newer is needed and only .*16/bin/pg_dump \(16\)"):
        backup_pg.find_tool("pg_dump", 17, path=path)
    with pytest.raises(BackupError, match=r"^pg_restore not found on PATH or .*postgresql-client-16"):
        backup_pg.find_tool("pg_restore", 16, path=str(tmp_path / "nothing"))
    monkeypatch.setattr(backup_pg, "PG_BIN_GLOBS", ())
    assert backup_pg.find_tool("pg_restore", 15, path=path) == tmp_path / "path" / "pg_restore"


def test_tools_get_the_password_from_the_environment_only() -> None:
    conninfo, env = backup_pg.libpq_target("postgresql+psycopg://ann:s3cr'et@db.example:5433/cat?sslmode=require")
    assert conninfo == "host='db.example' port='5433' user='ann' dbname='cat' sslmode='require'"
    assert "s3cr" not in conninfo and env["PGPASSWORD"] == "s3cr'et"


def test_store_blobs_lists_only_blob_files(tmp_path: Path) -> None:
    store = BlobStore(tmp_path)
    digests = sorted(store.put(bytes([i])) for i in range(3))
    store.derived(digests[0], "thumb", lambda: b"small")
    (store.path(digests[1]).parent / ".tmp-abc").write_bytes(b"half")
    (tmp_path / "README").write_text("not a blob")
    assert [b.digest for b in store_blobs(tmp_path)] == digests
