"""``textpnp synth generate`` renders outside transactions: another writer is not kept waiting by the renderer."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import time
from pathlib import Path

import pytest
from sqlalchemy import func, select

from server.db.engine import Database
from server.db.models import Dataset, Scene
from tests.conftest import TEXTPNP, Run


@pytest.mark.sqlite_only
def test_another_writer_gets_the_database_while_a_scene_renders(
    textpnp: Run, database: Database, tmp_path: Path
) -> None:
    textpnp("synth", "products", "demo")
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": database.url}
    args = ["synth", "generate", "--dataset", "slow", "--scenes", "1", "--views", "30", "--objects", "3"]
    proc = subprocess.Popen([str(TEXTPNP), *args], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while True:  # the dataset is there: generation has read the catalog and is rendering its scene
            with database.read_session() as session:
                if session.scalar(select(func.count()).select_from(Dataset).where(Dataset.name == "slow")):
                    break
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.02)
        path = database.url.removeprefix("sqlite:///")
        other = sqlite3.connect(path, timeout=0.5, isolation_level=None)
        try:
            other.execute("BEGIN IMMEDIATE")  # a writer's lock, as an API request takes it; waits at most 0.5 s
            other.execute("ROLLBACK")
        finally:
            other.close()
        with database.read_session() as session:
            assert session.scalar(select(func.count()).select_from(Scene)) == 0  # still rendering when we wrote
    finally:
        out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "1 scene(s) written (150 views)" in out
