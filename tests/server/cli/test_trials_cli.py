"""``textpnp trials report`` prints Table III (table, JSON or CSV, to stdout or a file) from the trials in the
catalog, and names the option that is wrong."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from robot.trial_record import Method
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import DatasetKind
from server.schemas.datasets import DatasetCreate
from server.services.datasets import create_dataset
from server.services.trials_store import open_run
from tests.conftest import Run
from tests.server.services.test_trials_report import fill
from tests.server.services.test_trials_store import build_bench

pytestmark = pytest.mark.sqlite_only  # the command reads what the services stored; those run on both backends


@pytest.fixture
def trials(database: Database, blobs: BlobStore) -> None:
    with database.write_session() as session:
        fill(session, blobs, build_bench(session))
        create_dataset(session, DatasetCreate(name="train", kind=DatasetKind.virtual_train))


def test_the_report_in_every_format(textpnp: Run, trials: None, tmp_path: Path) -> None:
    text = textpnp("trials", "report", "--benchmark", "bench").stdout  # perception: the newest run's (truth)
    assert "Table III: placement trials on benchmark 'bench', truth perception" in text
    single = next(line for line in text.splitlines() if line.startswith("Single-1"))
    assert single.split()[:8] == ["Single-1", "2", "1.00", "[0.34,", "1.00]", "0.50", "[0.09,", "0.91]"]
    assert "Retries at the end of each scene" in text

    data = json.loads(textpnp("trials", "report", "--benchmark", "bench", "--format", "json").stdout)
    assert data["runs"]["baseline"]["seed"] == 2 and len(data["rows"]) == 12
    older = json.loads(textpnp("trials", "report", "--benchmark", "bench", "--seed", "1", "--format", "json").stdout)
    assert older["runs"]["baseline"]["seed"] == 1 and older["runs"]["active"] is None
    assert older["rows"][0]["cells"]["baseline"]["place"]["successes"] == 2

    out = tmp_path / "reports" / "table3.csv"
    missing = textpnp("trials", "report", "--benchmark", "bench", "--out", str(out), check=False)
    assert missing.returncode == 1 and f"--out: the folder {out.parent} does not exist" in missing.stderr
    assert not out.parent.exists()  # a mistyped folder is not made
    out.parent.mkdir()
    done = textpnp(
        "trials", "report", "--benchmark", "bench", "--perception", "truth", "--format", "csv", "--out", str(out)
    )
    assert done.stdout == ""
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert [r["row"] for r in rows][:4] == ["Single-1", "Duplicated-2", "Multiple-2", "Clutter-3"]
    assert rows[0]["baseline_place_successes"] == "1" and rows[0]["active_place_rate"] == ""

    assert "active:   no run" in textpnp("trials", "report", "--benchmark", "bench", "--seed", "1").stdout


def test_report_errors_name_the_option(textpnp: Run, trials: None, tmp_path: Path) -> None:
    absent = textpnp("trials", "report", "--benchmark", "nope", check=False)
    assert absent.returncode == 1 and "benchmark: no dataset named 'nope'" in absent.stderr
    train = textpnp("trials", "report", "--benchmark", "train", check=False)
    assert train.returncode == 1 and "benchmark: 'train' is a virtual_train dataset, not a benchmark" in train.stderr
    perception = textpnp("trials", "report", "--benchmark", "bench", "--perception", "eyes", check=False)
    assert perception.returncode == 2 and "--perception" in perception.stderr
    seed = textpnp("trials", "report", "--benchmark", "bench", "--seed", "-1", check=False)
    assert seed.returncode == 1 and "--seed: a seed ≥ 0, got -1" in seed.stderr
    name = textpnp("trials", "report", "--benchmark", "../x", check=False)
    assert name.returncode == 1 and "--benchmark" in name.stderr
    fcn = textpnp("trials", "report", "--benchmark", "bench", "--perception", "fcn", check=False)
    assert fcn.returncode == 1 and "no trial run of bench with fcn perception: `textpnp trials run`" in fcn.stderr
    unseeded = textpnp("trials", "report", "--benchmark", "bench", "--seed", "9", "--model-id", "3", check=False)
    assert unseeded.returncode == 1 and "with truth perception (model 3, seed 9)" in unseeded.stderr
    folder = textpnp("trials", "report", "--benchmark", "bench", "--out", str(tmp_path), check=False)
    assert folder.returncode == 1 and "--out: cannot write" in folder.stderr


def test_runs_of_different_seeds_are_warned_about(textpnp: Run, trials: None, database: Database) -> None:
    same = textpnp("trials", "report", "--benchmark", "bench")
    assert "warning" not in same.stderr  # the newest runs of both methods have seed 2
    with database.write_session() as session:
        open_run(session, "bench", Method.active, "truth", None, 5, None, None)
        session.commit()
    mixed = textpnp("trials", "report", "--benchmark", "bench")
    assert mixed.returncode == 0
    assert "warning: the newest runs differ in seed (baseline seed 2, active seed 5): pass --seed S" in mixed.stderr
