"""``textpnp capture run`` with the real backends and a remote server: clear one-line errors when a driver package
is missing or a device or server cannot be reached; the views of a simulated run sent to a live server."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from sqlalchemy import select

from server.db.engine import Database
from server.db.models import View
from tests.conftest import TEXTPNP, LiveServer, Run, Tokens
from tests.fake_peers import loopback

ARGS = ["capture", "run", "--scene", "a", "--dataset", "b"]


@pytest.mark.sqlite_only  # the database only holds what the command stored
def test_backend_choices_are_checked(textpnp: Run) -> None:
    both = textpnp(*ARGS, "--sim", "--arm", "ur-rtde://robot", check=False)
    assert both.returncode == 1 and "choose one backend" in both.stderr
    half = textpnp(*ARGS, "--arm", "ur-rtde://robot", check=False)
    assert half.returncode == 1 and "--arm and --camera go together" in half.stderr
    scheme = textpnp(*ARGS, "--arm", "robot", "--camera", "realsense", check=False)
    assert scheme.returncode == 1 and "ur-rtde://HOST" in scheme.stderr
    token = textpnp(*ARGS, "--sim", "--server", "http://127.0.0.1:9", check=False)
    assert token.returncode == 1 and "--server and --token go together" in token.stderr


@pytest.mark.sqlite_only  # the database only holds what the command stored
def test_an_unreachable_controller_is_one_line(textpnp: Run) -> None:
    done = textpnp(*ARGS, "--arm", f"ur-rtde://{loopback(7, 17)}", "--camera", "realsense", check=False)
    assert done.returncode == 1, done.stderr
    assert "cannot connect the receive interface" in done.stderr and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines()[-1].startswith("error: --arm: ")  # a line of its own, naming --arm


@pytest.mark.sqlite_only  # the database only holds what the command stored
def test_a_missing_driver_package_is_one_line(textpnp: Run, tmp_path: Path, db_url: str) -> None:
    # a folder that shadows ur-rtde's rtde_receive with a module that cannot be imported, as where it is missing
    shadow = tmp_path / "shadow"
    (shadow / "rtde_receive").mkdir(parents=True)
    (shadow / "rtde_receive" / "__init__.py").write_text("raise ImportError('no ur-rtde here')\n")
    env = {**os.environ, "TEXTPNP_DATABASE_URL": db_url, "PYTHONPATH": str(shadow)}
    done = subprocess.run(
        [str(TEXTPNP), "capture", "calibrate", "--arm", "ur-rtde://robot", "--camera", "realsense"],
        env=env,
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 1
    assert "the driver package is not installed" in done.stderr and "pip install ur-rtde==1.6.5" in done.stderr
    assert "Traceback" not in done.stderr


def test_a_simulated_run_sent_to_a_server(
    textpnp: Run, live_server: LiveServer, tokens: Tokens, database: Database, tmp_path: Path, db_url: str
) -> None:
    textpnp("synth", "products", "demo")
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": db_url}
    env["TEXTPNP_TOKEN"] = tokens.admin
    args = [*ARGS, "--sim", "--objects", "1", "--server", live_server.url, "--protective-stop", "2"]
    done = subprocess.run([str(TEXTPNP), *args], env=env, input="n\n", capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert f"sending to {live_server.url} as admin" in done.stdout
    assert f"on {live_server.url}: 2 view(s) taken" in done.stdout
    with database.read_session() as session:
        assert sorted(session.scalars(select(View.index))) == [0, 1]
    refused = textpnp(*ARGS, "--sim", "--server", live_server.url, "--token", "tpnp_nope", check=False)
    assert refused.returncode == 1 and "refused the token" in refused.stderr
