"""``textpnp db backup DIR`` and ``textpnp db restore DIR`` as a user runs them: real processes, real databases."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import pytest
from sqlalchemy import select

from labeling.vocabulary import ProductShape
from server.blobs import BlobStore
from server.db import migrate
from server.db.engine import Database
from server.db.models import User
from server.schemas.products import ProductCreate
from server.services.backup import backup
from server.services.products import create_product
from server.settings import Settings
from tests.conftest import TEXTPNP, Run
from tests.server.services.test_backup import blob_files, empty_target, seed_catalog, table_rows


def _textpnp(env: dict[str, str], cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(TEXTPNP), *args], env={**os.environ, **env}, capture_output=True, text=True, timeout=120, cwd=cwd
    )


def test_backup_then_restore_into_a_new_database(
    textpnp: Run, database: Database, blobs: BlobStore, tmp_path: Path, db_url: str
) -> None:
    with database.write_session() as session:
        product = create_product(
            session,
            ProductCreate(
                slug="aurora", shape=ProductShape.box, brand_text="A", size_mm={"width": 1, "depth": 1, "height": 1}
            ),
        )
        admin = session.scalars(select(User).where(User.name == "admin")).one()
        session.expunge(admin)
    seed_catalog(database, blobs, admin, product.id, views=2)
    rows = table_rows(db_url)
    out = textpnp("db", "backup", "saved").stdout.strip().splitlines()
    kind = "sqlite" if db_url.startswith("sqlite") else "postgresql"
    assert len(out) == 1 and re.fullmatch(
        rf"backup saved: {kind} database at revision {migrate.head()} "
        rf"\({sum(len(r) for r in rows.values())} rows in {len(rows)} tables\), 4 blob\(s\), [\d.]+ MiB",
        out[0],
    ), out
    assert (tmp_path / "saved" / "manifest.json").is_file()
    with empty_target(db_url, tmp_path) as url:
        env = {"TEXTPNP_DATABASE_URL": url, "TEXTPNP_DATA_DIR": str(tmp_path / "restored")}
        done = _textpnp(env, tmp_path, "db", "restore", "saved")
        assert done.returncode == 0, done.stderr
        assert done.stdout.startswith("restored saved into ")
        assert f"at revision {migrate.head()}, 4 blob(s)" in done.stdout
        assert table_rows(url) == table_rows(db_url)
        assert blob_files(tmp_path / "restored" / "blobs") == blob_files(tmp_path / "data" / "blobs")


@pytest.mark.sqlite_only  # the messages do not depend on the database; the service tests cover PostgreSQL
def test_backup_and_restore_errors_are_one_line(textpnp: Run, tmp_path: Path, db_url: str) -> None:
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "x").write_text("mine")
    taken = textpnp("db", "backup", "taken", check=False)
    assert taken.returncode == 1
    assert taken.stderr.strip().splitlines()[-1] == (
        "error: taken: exists and is not empty; back up into a new or empty folder"
    )
    backup(Settings(data_dir=tmp_path / "data", database_url=db_url), tmp_path / "saved")  # in-process: quicker
    into_source = textpnp("db", "restore", "saved", check=False)
    assert into_source.returncode == 1
    last = into_source.stderr.strip().splitlines()[-1]
    assert last.startswith(f"error: database {db_url} is not empty (it holds 4 auth_tokens, 4 users)")
    assert last.endswith("point TEXTPNP_DATABASE_URL at a new one")
    nothing = textpnp("db", "restore", "taken", check=False)
    assert nothing.returncode == 1
    assert nothing.stderr.strip().splitlines()[-1] == (
        "error: taken: no manifest.json, so not a finished textpnp backup"
    )
