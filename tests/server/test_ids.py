"""Ids are never handed out twice: a deleted label's id (and a deleted view's) never comes back."""

from __future__ import annotations

from sqlalchemy import create_engine, text

from server.db import migrate
from tests.conftest import Api, Catalog
from tests.server.api.test_labels import make


def test_a_deleted_labels_id_is_never_returned_again(annotator: Api, catalog: Catalog) -> None:
    first = make(annotator, catalog).json()
    second = make(annotator, catalog).json()
    assert annotator.delete(f"/api/v1/labels/{second['id']}").status_code == 200
    third = make(annotator, catalog).json()
    assert third["id"] > second["id"]
    # a stale write made against the deleted label finds nothing, not someone else's new label
    stale = annotator.patch(f"/api/v1/labels/{second['id']}", json={"revision": 1, "instance": 9})
    assert stale.status_code == 404
    assert annotator.get(f"/api/v1/labels/{third['id']}").json()["instance"] == 0
    assert first["id"] < second["id"]


def test_every_sqlite_table_is_autoincrement_and_the_rebuild_keeps_rows(tmp_path) -> None:  # type: ignore[no-untyped-def]
    url = f"sqlite:///{tmp_path / 'ids.db'}"
    migrate.upgrade(url, "0003")
    engine = create_engine(url)
    with engine.begin() as c:
        c.execute(
            text("INSERT INTO datasets (name, kind, description, created_at) VALUES ('a', 'other', '', '2026-01-01')")
        )
        c.execute(
            text("INSERT INTO datasets (name, kind, description, created_at) VALUES ('b', 'other', '', '2026-01-01')")
        )
        c.execute(text("DELETE FROM datasets WHERE name = 'b'"))  # id 2 is free again before the migration
    engine.dispose()
    migrate.upgrade(url)
    engine = create_engine(url)
    with engine.begin() as c:
        tables: dict[str, str] = dict(c.execute(text("SELECT name, sql FROM sqlite_master WHERE type = 'table'")).all())
        ours = {n: sql for n, sql in tables.items() if not n.startswith(("sqlite_", "alembic"))}
        assert ours and all("AUTOINCREMENT" in sql for sql in ours.values()), ours
        assert [tuple(r) for r in c.execute(text("SELECT id, name FROM datasets"))] == [(1, "a")]
        c.execute(
            text("INSERT INTO datasets (name, kind, description, created_at) VALUES ('c', 'other', '', '2026-01-01')")
        )
        c.execute(text("DELETE FROM datasets WHERE name = 'c'"))
        c.execute(
            text("INSERT INTO datasets (name, kind, description, created_at) VALUES ('d', 'other', '', '2026-01-01')")
        )
        assert c.execute(text("SELECT id FROM datasets WHERE name = 'd'")).scalar() == 3
    engine.dispose()
