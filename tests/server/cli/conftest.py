from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

TEXTPNP = Path(sys.executable).with_name("textpnp")

Run = Callable[..., subprocess.CompletedProcess[str]]


@pytest.fixture
def textpnp(tmp_path: Path, db_url: str) -> Run:
    """Run the installed ``textpnp`` command against this test's database and a data folder of its own."""
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": db_url}

    def run(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        done = subprocess.run([str(TEXTPNP), *args], env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path)
        if check and done.returncode != 0:
            raise AssertionError(f"textpnp {' '.join(args)} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
        return done

    return run
