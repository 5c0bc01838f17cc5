"""The ``textpnp`` command as a user runs it: real processes, real databases."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from PIL import Image
from sqlalchemy import func, select

from server.db import migrate
from server.db.engine import Database
from server.db.models import Label, View
from server.services.users import user_for_token
from tests.conftest import Run, depth_bytes, png_bytes


def test_users_create_prints_token_and_password(textpnp: Run, database: Database) -> None:
    out = textpnp("users", "create", "bob", "--role", "reviewer").stdout
    token = re.search(r"API token: (\S+)", out)
    password = re.search(r"password:\s+(\S+)", out)
    assert token and password and len(password.group(1)) >= 12
    with database.read_session() as session:
        user = user_for_token(session, token.group(1))
        assert user is not None and user.name == "bob" and user.role.value == "reviewer"
    given = textpnp("users", "create", "carl", "--role", "annotator", "--password", "correct-horse").stdout
    assert "correct-horse" in given


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_users_create_bad_input_is_one_line_and_nonzero(textpnp: Run) -> None:
    dup = textpnp("users", "create", "admin", "--role", "admin", check=False)
    assert dup.returncode == 1
    assert dup.stderr.strip().splitlines()[-1] == "error: a user named 'admin' already exists"
    short = textpnp("users", "create", "dora", "--role", "admin", "--password", "short", check=False)
    assert short.returncode == 1 and "error: password:" in short.stderr
    role = textpnp("users", "create", "dora", "--role", "king", check=False)
    assert role.returncode != 0 and "king" in role.stderr


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_db_commands(textpnp: Run) -> None:
    head = migrate.head()
    assert head == "0010"  # the newest script in migrations/versions
    assert re.search(rf"^{head} \(head is {head}\)", textpnp("db", "current").stdout)
    assert "base (empty)" in textpnp("db", "downgrade", "base").stdout
    assert head in textpnp("db", "upgrade").stdout


def _image_folder(root: Path, scenes: int, views: int) -> Path:
    for s in range(scenes):
        folder = root / f"scene{s}"
        folder.mkdir(parents=True)
        for v in range(views):
            (folder / f"v{v}.png").write_bytes(png_bytes(seed=10 * s + v))
            (folder / f"v{v}_depth.png").write_bytes(depth_bytes())
    return root


def test_views_import_and_rerun(textpnp: Run, tmp_path: Path, database: Database) -> None:
    images = _image_folder(tmp_path / "images", 2, 3)
    out = textpnp("views", "import", str(images), "--dataset", "captured").stdout
    assert "2 scene(s), 6 view(s) imported, 0 already there" in out
    (images / "scene1" / "v3.png").write_bytes(png_bytes(seed=99))
    again = textpnp("views", "import", str(images), "--dataset", "captured").stdout
    assert "1 view(s) imported, 6 already there" in again
    with database.read_session() as session:
        views = list(session.scalars(select(View).order_by(View.id)))
    assert len(views) == 7
    assert all(v.depth_blob for v in views[:6]) and views[6].depth_blob is None
    assert (views[0].width, views[0].height, views[0].cx) == (64, 48, 32.0)


def test_views_import_bad_file_imports_nothing(textpnp: Run, tmp_path: Path, database: Database) -> None:
    images = _image_folder(tmp_path / "images", 1, 3)
    Image.new("L", (64, 48)).save(images / "scene0" / "v1_depth.png")  # 8-bit depth
    done = textpnp("views", "import", str(images), "--dataset", "captured", check=False)
    assert done.returncode == 1
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and "v1_depth.png" in last and "16-bit" in last and "nothing imported" in last
    with database.read_session() as session:
        assert session.scalar(select(func.count()).select_from(View)) == 0
    missing = textpnp("views", "import", str(tmp_path / "nowhere"), "--dataset", "x", check=False)
    assert missing.returncode == 1 and "is not a folder" in missing.stderr


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_demo_builds_a_labelled_synthetic_dataset_once(textpnp: Run, database: Database) -> None:
    first = textpnp("demo", "--no-serve").stdout
    assert "3 synthetic scene(s) rendered (24 views)" in first
    assert re.search(r"password:\s+\S{12,}", first) and "http://127.0.0.1:8000/" in first
    second = textpnp("demo", "--no-serve").stdout
    assert "0 synthetic scene(s) rendered (0 views), 3 already there" in second
    with database.read_session() as session:
        labels = session.scalar(select(func.count()).select_from(Label))
    assert labels is not None and labels >= 24
