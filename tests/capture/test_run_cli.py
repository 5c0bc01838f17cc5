"""``textpnp capture run --sim``: a process killed mid-scene and run again completes the scene, nothing twice."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from sqlalchemy import func, select

from server.db.engine import Database
from server.db.models import Label, Scene, View
from tests.conftest import TEXTPNP, Run

ARGS = ["capture", "run", "--sim", "--scene", "tote-1", "--dataset", "captured", "--objects", "3"]


def _views(database: Database) -> int:
    with database.read_session() as session:
        return session.scalar(select(func.count()).select_from(View)) or 0


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_killed_mid_scene_then_rerun_gives_exactly_31_views(textpnp: Run, database: Database, tmp_path: Path) -> None:
    textpnp("synth", "products", "demo")
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": database.url}
    proc = subprocess.Popen(
        [str(TEXTPNP), *ARGS, "--drop-rate", "0.1"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        deadline = time.monotonic() + 120
        while _views(database) < 3:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.01)
    finally:
        proc.send_signal(signal.SIGKILL)  # a crash: no clean-up of any kind
        proc.communicate(timeout=60)
    stored = _views(database)
    assert 3 <= stored < 31, "the kill came too late to test resuming"
    done = textpnp(*ARGS, "--drop-rate", "0.1")
    assert f"{stored} already stored" in done.stdout, done.stdout
    with database.read_session() as session:
        indices = session.scalars(select(View.index)).all()
        assert sorted(indices) == list(range(31))  # exactly 31 rows, none twice
        assert session.scalar(select(func.count()).select_from(Scene)) == 1
        assert session.scalar(select(func.count()).select_from(Label)), "no labels stored"
    again = textpnp(*ARGS)
    assert "0 view(s) taken, 0 missing, 31 already stored" in again.stdout
    assert _views(database) == 31


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_a_protective_stop_asks_and_a_no_stops_the_run(textpnp: Run, database: Database, tmp_path: Path) -> None:
    textpnp("synth", "products", "demo")
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": database.url}
    done = subprocess.run(
        [str(TEXTPNP), *ARGS, "--protective-stop", "2"], env=env, input="n\n", capture_output=True, text=True
    )
    assert done.returncode == 2, done.stderr
    assert "unlock the arm and go on?" in done.stdout
    assert "2 view(s) taken" in done.stdout and "run the same command again" in done.stdout
    assert _views(database) == 2


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_no_answer_at_a_protective_stop_stops_the_run_with_its_report(
    textpnp: Run, database: Database, tmp_path: Path
) -> None:
    textpnp("synth", "products", "demo")
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": database.url}
    # "y" to the first stop, then the input ends (a script, a closed terminal) at the second
    args = [*ARGS, "--objects", "1", "--protective-stop", "1", "--protective-stop", "2"]
    done = subprocess.run([str(TEXTPNP), *args], env=env, input="y\n", capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert "Aborted" not in done.stderr + done.stdout
    assert "1 view(s) taken" in done.stdout and "run the same command again" in done.stdout
    assert _views(database) == 1


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_ctrl_c_mid_scene_says_how_to_resume(textpnp: Run, database: Database, tmp_path: Path) -> None:
    textpnp("synth", "products", "demo")
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": database.url}
    proc = subprocess.Popen(
        [str(TEXTPNP), *ARGS],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a test run started in the background ignores SIGINT, and its children would inherit that
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 120
        while _views(database) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.01)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("interrupted: the views stored so far stay stored")
    assert 2 <= _views(database) < 31


def test_capture_run_needs_sim(textpnp: Run) -> None:
    done = textpnp("capture", "run", "--scene", "a", "--dataset", "b", check=False)
    assert done.returncode == 1 and "--sim" in done.stderr
