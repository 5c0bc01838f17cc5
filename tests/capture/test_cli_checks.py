"""``textpnp capture`` options checked before any work, in process (typer's runner): a one-line error naming the
option, no traceback, nothing left behind; the progress bar of a resumed run."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from server.cli import capture as cli

RUN = ["run", "--scene", "a", "--dataset", "b"]


def _invoke(*args: str, env: dict[str, str] | None = None) -> Result:
    return CliRunner().invoke(cli.app, list(args), env=env)


def _one_line_error(result: Result, starts: str) -> None:
    assert result.exit_code == 1, (result.stdout, result.stderr, result.exception)
    assert "Traceback" not in result.stderr and not isinstance(result.exception, (ValueError, OSError))
    assert result.stderr.strip().splitlines()[-1].startswith(starts), result.stderr


def test_out_that_is_a_folder_or_no_png_is_refused_before_any_work(tmp_path: Path) -> None:
    folder = tmp_path / "pictures"
    folder.mkdir()
    for command, out, starts in (
        (("plan",), folder, "error: --out: expected a file name"),
        (("plan",), tmp_path / "plan.jpg", "error: --out: expected a .png file"),
        (("calibrate", "--sim"), folder, "error: --out: expected a file name"),
    ):
        result = _invoke(*command, "--out", str(out))
        _one_line_error(result, starts)
        assert "views reachable" not in result.stdout  # refused before the plan was printed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pictures"]  # no "pictures.part" or "plan.jpg"


@pytest.mark.parametrize("option", ["--pose-noise-mm", "--pose-noise-deg"])
@pytest.mark.parametrize("value", ["nan", "inf", "-1"])
def test_calibrate_pose_noise_must_be_a_finite_non_negative_number(option: str, value: str, tmp_path: Path) -> None:
    result = _invoke("calibrate", "--sim", option, value, "--out", str(tmp_path / "h.json"))
    _one_line_error(result, f"error: {option}: must be a finite number")


def test_run_options_are_checked_before_anything_is_opened() -> None:
    for args, starts in (
        (("--sim", "--protective-stop", "-1"), "error: --protective-stop: arm moves count from 0"),
        (("--sim", "--server", "ftp://host", "--token", "t"), "error: --server: expected an http:// or https://"),
        (("--sim", "--server", "http://", "--token", "t"), "error: --server: expected an http:// or https://"),
        (("--sim", "--server", "localhost:8000", "--token", "t"), "error: --server: expected an http:// or https://"),
        # the camera's spec is checked before the arm is connected (nothing listens at 127.0.0.1:30004 here)
        (("--arm", "ur-rtde://127.0.0.1", "--camera", "kinect"), "error: --camera: expected realsense"),
        (("--arm", "robot", "--camera", "realsense"), "error: --arm: expected ur-rtde://HOST"),
    ):
        _one_line_error(_invoke(*RUN, *args), starts)


def test_a_token_in_the_environment_is_no_error_without_server() -> None:
    # $TEXTPNP_TOKEN exported for other commands: a run into the local catalog goes on (to the next check here)
    env = {"TEXTPNP_TOKEN": "tpnp_elsewhere"}
    _one_line_error(
        _invoke(*RUN, "--sim", "--protective-stop", "-1", env=env), "error: --protective-stop: arm moves count"
    )
    # a --token given on the command line without --server is still a mistake
    _one_line_error(_invoke(*RUN, "--sim", "--token", "t"), "error: --server and --token go together")


def test_the_bar_is_drawn_at_the_first_view_and_counts_only_this_runs_views(
    capsys: pytest.CaptureFixture[str],
) -> None:
    bar, progress = cli._bar("capture s")
    assert capsys.readouterr().err == ""  # nothing drawn yet: an error before the first view is a line of its own
    progress(16, 31)  # a resumed run: 16 views were stored before
    progress(17, 31)
    assert bar.bar is not None
    info = bar.bar.format_dict
    assert (info["n"], info["total"], info["initial"]) == (17, 31, 16)  # rate and ETA count 1 view, not 17
    bar.close()
    assert "17/31" in capsys.readouterr().err
