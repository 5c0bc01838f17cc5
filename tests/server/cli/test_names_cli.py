"""Every CLI command that creates a dataset refuses an unsafe name (server.schemas.names) in one line."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import func, select

from server.db.engine import Database
from server.db.models import Dataset
from tests.conftest import Run


@pytest.mark.sqlite_only
@pytest.mark.parametrize(
    "command",
    [
        ["views", "import", "{folder}"],
        ["synth", "generate", "--scenes", "1", "--views", "1"],
        ["import", "labelme", "{folder}"],
        ["import", "coco", "{folder}/x.json"],
    ],
    ids=lambda c: " ".join(c[:2]),
)
def test_unsafe_dataset_names_are_refused_before_anything_is_done(
    textpnp: Run, tmp_path: Path, database: Database, command: list[str]
) -> None:
    folder = tmp_path / "in"
    folder.mkdir()
    args = [part.replace("{folder}", str(folder)) for part in command]
    done = textpnp(*args, "--dataset", "../../etc", check=False)
    assert done.returncode == 1, done.stdout + done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("error: --dataset: ") and "'/'" in last, last
    with database.read_session() as session:
        assert session.scalar(select(func.count()).select_from(Dataset)) == 0
