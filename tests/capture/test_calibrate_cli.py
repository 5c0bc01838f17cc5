"""``textpnp capture calibrate --sim``: the residuals table per method, the chosen one, the file ``capture run
--hand-eye`` then loads; and its errors."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from capture.calibration import METHODS, load_hand_eye
from capture.calibration_sim import SIM_TRUE_T_FLANGE_CAM
from capture.kinematics import pose_error
from tests.conftest import TEXTPNP, Run


@pytest.mark.sqlite_only  # the database only holds what the command stored
def test_calibrate_prints_every_method_and_writes_the_chosen_one(textpnp: Run, tmp_path: Path) -> None:
    out = tmp_path / "hand_eye.json"
    done = textpnp("capture", "calibrate", "--sim", "--poses", "15", "--out", str(out))
    lines = done.stdout.splitlines()
    assert "15 of 15 views used" in done.stdout
    header = next(i for i, line in enumerate(lines) if line.startswith("method"))
    assert "spread mm" in lines[header] and "error mm" in lines[header]
    rows = {line.split()[0]: line for line in lines[header + 1 : header + 1 + len(METHODS)]}
    assert set(rows) == set(METHODS)
    chosen = [name for name, line in rows.items() if line.endswith("<- chosen")]
    assert len(chosen) == 1
    data = json.loads(out.read_text())
    assert data["method"] == chosen[0] and f"chosen: {chosen[0]}" in done.stdout
    dt, dr = pose_error(load_hand_eye(out), SIM_TRUE_T_FLANGE_CAM)
    assert dt < 2.0 and np.degrees(dr) < 0.2
    assert "calibrate" in done.stderr and "view" in done.stderr  # the progress bar


@pytest.mark.sqlite_only  # the database only holds what the command stored
def test_capture_run_takes_the_calibrated_mount(textpnp: Run, tmp_path: Path, db_url: str) -> None:
    out = tmp_path / "hand_eye.json"
    textpnp("capture", "calibrate", "--sim", "--poses", "6", "--pose-noise-mm", "0", "--out", str(out))
    textpnp("synth", "products", "demo")
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": db_url}
    args = ["capture", "run", "--sim", "--scene", "s", "--dataset", "d", "--hand-eye", str(out)]
    done = subprocess.run(
        [str(TEXTPNP), *args, "--protective-stop", "1"], env=env, input="n\n", capture_output=True, text=True
    )
    assert done.returncode == 2, done.stderr
    assert "1 view(s) taken" in done.stdout
    broken = tmp_path / "broken.json"
    broken.write_text("{}")
    failed = textpnp(*args[:-1], str(broken), check=False)
    assert failed.returncode == 1 and "--hand-eye" in failed.stderr and "not a hand-eye file" in failed.stderr


@pytest.mark.sqlite_only  # the database only holds what the command stored
def test_calibrate_errors_are_one_line(textpnp: Run, tmp_path: Path) -> None:
    few = textpnp("capture", "calibrate", "--sim", "--poses", "2", "--out", str(tmp_path / "a.json"), check=False)
    assert few.returncode == 1 and "at least 3" in few.stderr
    none = textpnp("capture", "calibrate", check=False)
    assert none.returncode == 1 and "choose one backend" in none.stderr
    lost = textpnp("capture", "calibrate", "--sim", "--out", str(tmp_path / "no" / "a.json"), check=False)
    assert lost.returncode == 1 and "does not exist" in lost.stderr
    assert not (tmp_path / "a.json").exists()
