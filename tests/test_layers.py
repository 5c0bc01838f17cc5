"""The import layers of DESIGN.md hold (``lint-imports``), and a wrong-way import breaks them with its line."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).parent / "lint-imports"
PACKAGES = ("migrations", "server", "robot", "capture", "synth", "labeling", "web")


def _lint(root: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(root)}  # the copies under root, not the installed checkout
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache"], cwd=root, env=env, capture_output=True, text=True, timeout=120
    )


def _copy(tmp_path: Path) -> Path:
    root = tmp_path / "tree"
    root.mkdir()
    shutil.copy(ROOT / "pyproject.toml", root)
    for package in PACKAGES:
        shutil.copytree(ROOT / package, root / package, ignore=shutil.ignore_patterns("__pycache__", "static"))
    return root


def test_the_layers_hold(tmp_path: Path) -> None:
    result = _lint(_copy(tmp_path))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def test_a_pipeline_importing_the_server_breaks_the_layers(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    target = root / "synth" / "augment.py"
    target.write_text(target.read_text() + "\nfrom server.db import models  # noqa: E402,F401\n")
    result = _lint(root)
    assert result.returncode != 0
    assert "Layers: migrations > server > robot > capture > synth > labeling BROKEN" in result.stdout
    assert "synth.augment -> server.db.models" in result.stdout


def test_the_domain_importing_the_database_stack_is_forbidden(tmp_path: Path) -> None:
    root = _copy(tmp_path)
    target = root / "labeling" / "criteria.py"
    target.write_text(target.read_text() + "\nimport sqlalchemy  # noqa: E402,F401\n")
    result = _lint(root)
    assert result.returncode != 0
    assert "labeling is the pure domain: no web, database or renderer stack BROKEN" in result.stdout
    assert "labeling.criteria -> sqlalchemy" in result.stdout
