"""``textpnp robot``: bad input is a one-line error naming the option or the field, exit status 1, nothing left
behind (the commands that need no catalog, so the file stays quick)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
import typer

from robot.cell_file import default_cell, dump_cell, parse_cell
from server.cli import robot as robot_cli
from server.db.engine import Database
from tests.conftest import Run


def _one_line_error(done_stderr: str) -> str:
    lines = [line for line in done_stderr.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and "Traceback" not in done_stderr, done_stderr
    return lines[0]


def test_a_bad_cell_file_names_the_file_once_and_the_field(textpnp: Run, tmp_path: Path) -> None:
    bad = tmp_path / "typo.toml"
    bad.write_text(dump_cell(default_cell()).replace("wall_mm = 8.0", "wal_mm = 8.0", 1))
    done = textpnp("robot", "cell", "--cell", str(bad), check=False)
    assert done.returncode == 1 and done.stdout == ""
    line = _one_line_error(done.stderr)
    assert line == f"error: --cell {bad}: totes.cluttered: unknown key 'wal_mm' (known: inner_mm, pose, wall_mm)"


def test_a_folder_as_the_cell_file_is_a_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # in-process (the command's own helper): each `textpnp` run costs seconds of imports
    with pytest.raises(typer.Exit) as exit_:
        robot_cli.cell_description(tmp_path)
    assert exit_.value.exit_code == 1
    assert _one_line_error(capsys.readouterr().err).startswith(f"error: --cell: cannot read '{tmp_path}'")


def test_fcn_suction_without_the_object_model_is_refused_before_any_attempt(textpnp: Run, tmp_path: Path) -> None:
    before = set(tmp_path.iterdir())
    done = textpnp("robot", "pick", "--tool", "suction", "--perception", "fcn", "--model", "1", check=False)
    assert done.returncode == 1 and "pick" not in done.stdout
    assert _one_line_error(done.stderr).startswith("error: --object-model: the object model's id is needed")
    assert set(tmp_path.iterdir()) == before


def test_a_missing_brand_model_names_the_option(textpnp: Run, database: Database) -> None:
    done = textpnp("robot", "pick", "--tool", "two-finger", "--perception", "fcn", "--model", "99", check=False)
    assert done.returncode == 1
    assert _one_line_error(done.stderr) == "error: --model: model 99 does not exist"


def test_a_checked_cell_file_is_written_as_it_is_with_its_comments(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mine = tmp_path / "mine.toml"
    text = dump_cell(default_cell()).replace("[shelf]", "# our shelf: moved 2 cm on 2026-12-01\n[shelf]", 1)
    mine.write_text(text)
    out = tmp_path / "copy.toml"
    robot_cli.cell(cell=mine, out=out, expand=False)
    assert out.read_text() == text and capsys.readouterr().out == f"wrote {out}\n"
    robot_cli.cell(cell=mine, out=None, expand=False)
    assert capsys.readouterr().out == text
    # --expand writes every field (here: the same fields, without the comment)
    robot_cli.cell(cell=mine, out=out, expand=True)
    assert out.read_text() == dump_cell(default_cell())
    # and refuses to overwrite the file it read
    with pytest.raises(typer.Exit):
        robot_cli.cell(cell=mine, out=mine, expand=True)
    assert "--expand would drop its comments" in _one_line_error(capsys.readouterr().err)
    assert mine.read_text() == text


def test_the_paper_cell_is_printed_as_its_bundled_file_with_its_comments(capsys: pytest.CaptureFixture[str]) -> None:
    robot_cli.cell(cell=None, out=None, expand=False)
    text = capsys.readouterr().out
    assert text.startswith("# ") and "# World frame: the cluttered tote's floor centre" in text
    assert parse_cell(tomllib.loads(text)) == default_cell()
    robot_cli.cell(cell=None, out=None, expand=True)
    assert capsys.readouterr().out == dump_cell(default_cell())
