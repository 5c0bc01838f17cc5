"""The simulated hand-eye calibration: a ChArUco board lying in the tote, rendered through synth's renderer from
the pose the arm actually reached, with a wrist camera mounted where the cell's nominal ``T_flange_cam`` is not.

Where the noise enters: the arm's *reported* flange pose is off the pose it really reached by a random rigid
motion drawn at every move (``pose_noise_mm`` σ per axis, ``pose_noise_deg`` σ per axis), as a real arm's
kinematic calibration and repeatability leave it; the camera renders from the real pose, the solver sees the
reported one. Units: millimetres and degrees at the interface, radians inside; ``T_a_b`` 4×4 matrices.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from capture.calibration import HandEyeCalibration, calibration_poses, collect_observations, solve_hand_eye
from capture.cell import Cell
from capture.charuco import BoardSpec
from capture.kinematics import rotation_from_axis_angle
from capture.sim import SimArm, SimCamera, SimScene

BOARD_THICKNESS_MM = 3.0
BOARD_PX_PER_MM = 4.0  # texture resolution: 0.25 mm a texel, finer than the camera's ≈ 0.6 mm a pixel at 350 mm
BOARD_MARGIN_MM = 10.0
BOARD_INSTANCE = 1


def _offset(
    translation_mm: tuple[float, float, float], axis: tuple[float, float, float], deg: float
) -> NDArray[np.float64]:
    T = np.eye(4)
    k = np.asarray(axis, np.float64)
    T[:3, :3] = rotation_from_axis_angle(k / np.linalg.norm(k) * math.radians(deg))
    T[:3, 3] = translation_mm
    return T


# The simulated camera's real mount: 1.5, -2.0, 3.0 mm and 0.8° off the nominal bracket of capture.cell, as a
# bracket's machining and the camera's own optical centre leave it. The calibration must find this, not the nominal.
SIM_TRUE_T_FLANGE_CAM: NDArray[np.float64] = Cell().T_flange_cam @ _offset((1.5, -2.0, 3.0), (0.3, 1.0, -0.4), 0.8)


class MisreportingArm:
    """An :class:`~capture.hardware.Arm` over a :class:`SimArm` whose reported flange pose is off the pose it
    really reached by a fresh random rigid motion after every move; everything else passes through."""

    def __init__(self, arm: SimArm, rng: np.random.Generator, noise_mm: float, noise_deg: float) -> None:
        if noise_mm < 0 or noise_deg < 0:
            raise ValueError("pose noise: must not be negative")
        self.arm, self._rng = arm, rng
        self._noise_mm, self._noise_rad = noise_mm, math.radians(noise_deg)
        self._offset = np.eye(4)

    def _draw(self) -> None:
        self._offset = np.eye(4)
        self._offset[:3, :3] = rotation_from_axis_angle(self._rng.normal(0.0, self._noise_rad, 3))
        self._offset[:3, 3] = self._rng.normal(0.0, self._noise_mm, 3)

    def move_joints(self, joints: NDArray[np.float64]) -> None:
        self.arm.move_joints(joints)
        self._draw()

    def move_pose(self, T_base_flange: NDArray[np.float64]) -> None:
        self.arm.move_pose(T_base_flange)
        self._draw()

    def actual_joints(self) -> NDArray[np.float64]:
        return self.arm.actual_joints()

    def actual_tcp_pose(self) -> NDArray[np.float64]:
        return self.arm.actual_tcp_pose() @ self._offset

    def stop(self) -> None:
        self.arm.stop()

    @property
    def protective_stopped(self) -> bool:
        return self.arm.protective_stopped

    def unlock_protective_stop(self) -> None:
        self.arm.unlock_protective_stop()


def T_obj_board(spec: BoardSpec, margin_mm: float = BOARD_MARGIN_MM) -> NDArray[np.float64]:  # noqa: N802
    """The board frame in the frame of the flat box that carries the board's image on its top face (synth's box
    frame: origin at the centre, top +z; the image's top edge toward +y, its right toward +x)."""
    width, height = spec.size_mm
    T = np.diag([1.0, -1.0, -1.0, 1.0])  # board x = box x, board y (down the image) = -y, board z (into it) = -z
    T[:3, 3] = (-width / 2, height / 2, BOARD_THICKNESS_MM / 2)
    return T


def board_scene(
    spec: BoardSpec, tote_mm: tuple[float, float, float], T_world_obj: NDArray[np.float64] | None = None
) -> SimScene:
    """A scene of the board alone, as a thin flat box (the board's image on top, white elsewhere) lying on the
    tote's floor at its centre (or at ``T_world_obj``, the box's centre in the tote frame, mm)."""
    from synth.render import Placed

    width, height = spec.size_mm
    size = {"width": width + 2 * BOARD_MARGIN_MM, "depth": height + 2 * BOARD_MARGIN_MM, "height": BOARD_THICKNESS_MM}
    top = Image.fromarray(spec.image(BOARD_PX_PER_MM, BOARD_MARGIN_MM)).convert("RGB")
    white = Image.new("RGB", (16, 16), (235, 235, 235))
    faces = {name: white for name in ("front", "back", "left", "right", "bottom")} | {"top": top}
    if T_world_obj is None:
        T_world_obj = np.eye(4)
        T_world_obj[2, 3] = BOARD_THICKNESS_MM / 2
    placed = Placed(BOARD_INSTANCE, "box", size, faces, None, None, np.asarray(T_world_obj, np.float64))
    return SimScene((placed,), tote_mm)


@dataclass(frozen=True)
class SimCalibration:
    """A simulated calibration's result, the camera mount it had to find, and where the board really lay
    (``T_base_board``, mm)."""

    calibration: HandEyeCalibration
    truth: NDArray[np.float64]
    T_base_board: NDArray[np.float64]


def simulate_calibration(
    poses: int = 15,
    *,
    pose_noise_mm: float = 0.5,
    pose_noise_deg: float = 0.1,
    seed: int = 0,
    spec: BoardSpec | None = None,
    cell: Cell | None = None,
    truth: NDArray[np.float64] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SimCalibration:
    """Calibrate the simulated cell: ``poses`` views of the board (see :func:`calibration_poses`, planned with the
    cell's nominal hand-eye transform), rendered through the camera's true mount ``truth`` (default
    :data:`SIM_TRUE_T_FLANGE_CAM`), solved from the arm's noisy reported poses."""
    spec = spec or BoardSpec()
    cell = cell or Cell()
    truth = SIM_TRUE_T_FLANGE_CAM if truth is None else np.asarray(truth, np.float64)
    rng = np.random.default_rng([seed])
    arm = SimArm(cell.home_joints)
    reporting = MisreportingArm(arm, rng, pose_noise_mm, pose_noise_deg)
    scene = board_scene(spec, cell.tote_size_mm)
    camera = SimCamera(scene, arm, replace(cell, T_flange_cam=truth), rng)
    try:
        observations = collect_observations(reporting, camera, calibration_poses(cell, poses), spec, progress=progress)
    finally:
        from synth.gl import release_contexts

        camera.close()
        release_contexts()
    T_base_board = cell.T_base_tote @ scene.placed[0].T_world_obj @ T_obj_board(spec)
    return SimCalibration(solve_hand_eye(observations, spec), truth, T_base_board)
