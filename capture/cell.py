"""The capture cell's geometry: where the tote stands in the arm's base frame, the wrist camera's hand-eye
transform, the arm's home pose and the clearance margins.

Units: millimetres and radians; poses ``T_a_b`` are 4×4 matrices. ``base`` is the UR5's DH base frame (see
:mod:`capture.kinematics`); the tote frame is synth's world frame: origin at the centre of the tote's floor, z up,
x along the tote's length, so a simulated scene renders unchanged and ``T_world_cam = T_tote_base @ T_base_cam``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from synth.views import SR300

# The SR300 on a bracket beside the gripper: optical axis parallel to the tool axis, 75 mm off it toward the
# image's bottom (the views keep the flange on the tote's far side of the camera, away from the base column the wrist
# cannot come near) and 45 mm out from the flange face, image x along the flange's x. A nominal value until a
# hand-eye calibration measures one.
DEFAULT_T_FLANGE_CAM: NDArray[np.float64] = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 75.0], [0.0, 0.0, 1.0, 45.0], [0.0, 0.0, 0.0, 1.0]]
)
# Shoulder up, elbow up, tool pointing down, reaching toward +x: above the default tote.
HOME_JOINTS_RAD: NDArray[np.float64] = np.array([math.pi, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
# the tote's floor 450 mm in front of the base and 100 mm below it (the arm on a riser plate on the same table):
# there the UR5 reaches all 31 views at the default stand-off, from 420 to 500 mm out
DEFAULT_TOTE_POSITION_MM = (450.0, 0.0, -100.0)
DEFAULT_TOTE_SIZE_MM = (400.0, 300.0, 150.0)  # inner length, width, height: synth's tote


def _default_hand_eye() -> NDArray[np.float64]:
    return DEFAULT_T_FLANGE_CAM.copy()


def _default_home() -> NDArray[np.float64]:
    return HOME_JOINTS_RAD.copy()


def _sr300() -> dict[str, float]:
    return {k: float(v) for k, v in SR300.items()}


@dataclass(frozen=True)
class Cell:
    """A capture cell.

    ``tote_mm``: the centre of the tote's floor in the base frame; ``tote_size_mm``: inner length (along base x),
    width, height; the tote stands on the table (the table's top is the tote floor's height). ``aim_height_mm``: the
    views aim at this height above the tote floor's centre (where the products lie). ``clearance_mm``: how far the
    camera and the flange must stay above the tote's rim, and the elbow and wrists above the table.
    ``intrinsics``: the colour camera's pinhole model (px), for drawing frusta and for the simulated camera.
    """

    tote_mm: tuple[float, float, float] = DEFAULT_TOTE_POSITION_MM
    tote_size_mm: tuple[float, float, float] = DEFAULT_TOTE_SIZE_MM
    aim_height_mm: float = 40.0
    clearance_mm: float = 30.0
    T_flange_cam: NDArray[np.float64] = field(default_factory=_default_hand_eye)
    home_joints: NDArray[np.float64] = field(default_factory=_default_home)
    intrinsics: dict[str, float] = field(default_factory=_sr300)

    @property
    def T_base_tote(self) -> NDArray[np.float64]:  # noqa: N802 (frames in names)
        """The tote frame (synth's world) in the base frame."""
        T = np.eye(4)
        T[:3, 3] = self.tote_mm
        return T

    @property
    def target_mm(self) -> NDArray[np.float64]:
        """Where every view aims, in the base frame."""
        return np.array([self.tote_mm[0], self.tote_mm[1], self.tote_mm[2] + self.aim_height_mm])

    @property
    def rim_z_mm(self) -> float:
        return self.tote_mm[2] + self.tote_size_mm[2]

    @property
    def table_z_mm(self) -> float:
        return self.tote_mm[2]
