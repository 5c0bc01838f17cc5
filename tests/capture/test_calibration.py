"""Hand-eye calibration: the simulated cell's camera mount recovered from rendered ChArUco views and noisy arm poses;
views without the board skipped and reported; too few views refused; the result's file written and read back."""

from __future__ import annotations

import json
import math
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from capture.calibration import (
    METHODS,
    CalibrationError,
    HandEyeFileError,
    calibration_poses,
    collect_observations,
    load_hand_eye,
    save_hand_eye,
    solve_hand_eye,
)
from capture.calibration_sim import SIM_TRUE_T_FLANGE_CAM, board_scene, simulate_calibration
from capture.cell import Cell
from capture.charuco import BoardSpec, detect_board
from capture.hardware import RGBD, Intrinsics
from capture.kinematics import pose_error
from capture.sim import SimArm, SimCamera


@pytest.fixture(scope="module")
def simulated() -> object:
    return simulate_calibration(15, pose_noise_mm=0.5, pose_noise_deg=0.1, seed=0)


def test_15_noisy_views_recover_the_mount_within_2_mm_and_0_2_degrees(simulated: object) -> None:
    from capture.calibration_sim import SimCalibration

    assert isinstance(simulated, SimCalibration)
    calibration = simulated.calibration
    assert calibration.views_used == tuple(range(15)) and calibration.skipped == ()
    dt, dr = pose_error(calibration.T_flange_cam, simulated.truth)
    assert dt < 2.0 and math.degrees(dr) < 0.2, (dt, math.degrees(dr))
    # the nominal mount the poses were planned with is further off than that: the calibration measured something
    dt_nominal, dr_nominal = pose_error(Cell().T_flange_cam, SIM_TRUE_T_FLANGE_CAM)
    assert dt_nominal > 3.0 and math.degrees(dr_nominal) > 0.5
    assert [m.method for m in calibration.methods] == list(METHODS)
    chosen = calibration.result(calibration.method)
    assert chosen.spread_mm == min(m.spread_mm for m in calibration.methods)
    # 0.5 mm / 0.1° of noise per pose: the board's corners scatter by about that much, no more
    assert 0.3 < chosen.spread_mm < 3.0 and chosen.rotation_deg < 0.5
    datetime.fromisoformat(calibration.date)
    # the views agree on where the board lies, and that is where it lay
    board_dt, board_dr = pose_error(calibration.T_base_board, simulated.T_base_board)
    assert board_dt < 2.0 and math.degrees(board_dr) < 0.2


class CoveredCamera(SimCamera):
    """The simulated camera with the grabs numbered in ``covered`` (0-based) seeing a grey sheet over the tote."""

    def __init__(self, *args: object, covered: set[int], **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.covered, self.grabs = covered, 0

    def capture(self) -> RGBD:
        frame = super().capture()
        number, self.grabs = self.grabs, self.grabs + 1
        if number in self.covered:
            return RGBD(np.full_like(frame.colour, 128), frame.depth)
        return frame


def test_a_view_without_the_board_is_skipped_and_reported() -> None:
    cell, spec = Cell(), BoardSpec()
    arm = SimArm(cell.home_joints)
    camera = CoveredCamera(board_scene(spec, cell.tote_size_mm), arm, cell, covered={2})
    try:
        observations = collect_observations(arm, camera, calibration_poses(cell, 6), spec)
    finally:
        camera.close()
    calibration = solve_hand_eye(observations, spec)
    assert calibration.skipped == ((2, "board not found"),)
    assert calibration.views_used == (0, 1, 3, 4, 5)
    dt, dr = pose_error(calibration.T_flange_cam, cell.T_flange_cam)  # no noise: close to exact
    assert dt < 1.0 and math.degrees(dr) < 0.2


def test_too_few_views_are_a_clear_error() -> None:
    cell, spec = Cell(), BoardSpec()
    arm = SimArm(cell.home_joints)
    camera = CoveredCamera(board_scene(spec, cell.tote_size_mm), arm, cell, covered={1, 2})
    try:
        observations = collect_observations(arm, camera, calibration_poses(cell, 4), spec)
    finally:
        camera.close()
    with pytest.raises(CalibrationError, match=r"2 view\(s\) with the board found, at least 3 needed") as error:
        solve_hand_eye(observations, spec)
    assert "view 1: board not found" in str(error.value)
    with pytest.raises(ValueError, match="at least 3"):
        calibration_poses(cell, 2)
    with pytest.raises(ValueError, match="the plan reaches 31 views, 40 asked"):
        calibration_poses(cell, 40)


def test_no_board_in_a_blank_image_and_a_grey_image_is_refused() -> None:
    spec, intrinsics = BoardSpec(), Intrinsics(615.0, 615.0, 320.0, 240.0, 640, 480)
    assert detect_board(np.full((480, 640, 3), 200, np.uint8), intrinsics, spec) is None
    with pytest.raises(ValueError, match="RGB"):
        detect_board(np.zeros((480, 640), np.uint8), intrinsics, spec)
    with pytest.raises(ValueError, match="marker_mm"):
        BoardSpec(marker_mm=40.0)


def test_the_result_file_is_written_atomically_and_read_back(simulated: object, tmp_path: Path) -> None:
    from capture.calibration_sim import SimCalibration

    assert isinstance(simulated, SimCalibration)
    path = tmp_path / "hand_eye.json"
    save_hand_eye(simulated.calibration, path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hand_eye.json"]  # no temporary file left
    np.testing.assert_allclose(load_hand_eye(path), simulated.calibration.T_flange_cam)
    data = json.loads(path.read_text())
    assert data["method"] == simulated.calibration.method and set(data["residuals"]) == set(METHODS)
    assert data["date"] == simulated.calibration.date and data["units"] == "mm"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "no such file"),
        ("{", "malformed JSON"),
        ('{"format": "other"}', "not a hand-eye file"),
        ('{"format": "textpnp-hand-eye/1", "units": "m", "T_flange_cam": []}', "units must be 'mm'"),
        ('{"format": "textpnp-hand-eye/1", "units": "mm", "T_flange_cam": [[1, 0]]}', "4 × 4"),
        (
            '{"format": "textpnp-hand-eye/1", "units": "mm", '
            '"T_flange_cam": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}',
            "no rotation",
        ),
        (
            '{"format": "textpnp-hand-eye/1", "units": "mm", '
            '"T_flange_cam": [[1, 0, 0, NaN], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}',
            "holds NaN or infinity",
        ),
    ],
)
def test_a_broken_file_names_its_problem(tmp_path: Path, content: str | None, message: str) -> None:
    path = tmp_path / "hand_eye.json"
    if content is not None:
        path.write_text(content)
    with pytest.raises(HandEyeFileError, match=message):
        load_hand_eye(path)


def test_a_file_that_cannot_be_written_leaves_no_part_file(simulated: object, tmp_path: Path) -> None:
    from capture.calibration_sim import SimCalibration

    assert isinstance(simulated, SimCalibration)
    target = tmp_path / "taken"
    target.mkdir()  # a folder where the file should go: the rename fails
    with pytest.raises(OSError):
        save_hand_eye(simulated.calibration, target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]
