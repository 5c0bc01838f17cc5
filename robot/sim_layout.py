"""Where everything stands in the simulated cell, as :mod:`robot.sim_model` builds it: :class:`SimCellLayout`, made
from a cell description (:meth:`SimCellLayout.from_cell`) so that the simulated and the real cell share one file.

Units: millimetres and degrees (joint angles in radians); poses in the world frame, synth's: origin at the centre of
the cluttered tote's floor, z up, x along the tote's length. What the simulation cannot build — a tilted arm base,
tote or shelf, a tool centre point off the flange's axis, a fixed camera that does not look straight down — is
refused by :meth:`SimCellLayout.from_cell` with a ValueError naming the cell file's field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from robot.arms import ArmSpeeds
from robot.cell_spec import CellDescription, Pose, default_cell
from robot.robotiq import GRIPPER_MODELS, GripperModel

GRIPPER_PALM_MM = 75.0  # the simulated gripper's body: the flange face to the palm's bottom, where the fingers hang
_LEVEL_TOL_DEG = 1e-9


def _rz(deg: float) -> NDArray[np.float64]:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pose_xyz_yaw(xyz_mm: Sequence[float], yaw_deg: float) -> NDArray[np.float64]:
    """A 4×4 pose (mm) at ``xyz_mm`` turned ``yaw_deg`` about z."""
    T = np.eye(4)
    T[:3, :3] = _rz(yaw_deg)
    T[:3, 3] = xyz_mm
    return T


@dataclass(frozen=True)
class ToteSpec:
    """A tote: ``centre_mm`` the centre of its floor's top (world, mm), ``yaw_deg`` about z, ``inner_mm`` inner
    length (along its x), width, height; walls and floor ``wall_mm`` thick."""

    centre_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    inner_mm: tuple[float, float, float] = (400.0, 300.0, 150.0)
    wall_mm: float = 8.0

    @property
    def T_world_tote(self) -> NDArray[np.float64]:  # noqa: N802 (frames in names)
        return pose_xyz_yaw(self.centre_mm, self.yaw_deg)


@dataclass(frozen=True)
class ShelfSpec:
    """A shelf of ``rows`` × ``columns`` open bins. ``origin_mm``: the centre of the shelf's front bottom edge
    (world, mm); its x axis, turned ``yaw_deg`` about z, points out of the bins' openings. ``bin_inner_mm``: inner
    width (along the shelf's y), depth (into the shelf), height; boards ``board_mm`` thick; the bottom row's floor
    ``floor_z_mm`` above the origin."""

    origin_mm: tuple[float, float, float]
    bin_inner_mm: tuple[float, float, float]
    yaw_deg: float = 0.0
    rows: int = 2
    columns: int = 3
    board_mm: float = 12.0
    floor_z_mm: float = 60.0

    def __post_init__(self) -> None:
        if self.rows < 1 or self.columns < 1:
            raise ValueError(f"rows, columns: at least 1 bin, got {self.rows} × {self.columns}")
        if min(self.bin_inner_mm) <= 0 or self.board_mm <= 0:
            raise ValueError(f"bin_inner_mm, board_mm: sizes must be > 0 mm, got {self.bin_inner_mm}, {self.board_mm}")

    def T_world_bins(self) -> list[NDArray[np.float64]]:  # noqa: N802 (frames in names)
        """Each bin's frame, row by row from the bottom, columns along the shelf's +y: origin at the centre of the
        bin's floor, x out of the opening, z up (the cell file's bins, :attr:`robot.cell_spec.ShelfSpec.bins`)."""
        w, depth, h = self.bin_inner_mm
        b = self.board_mm
        shelf = pose_xyz_yaw(self.origin_mm, self.yaw_deg)
        out = []
        for row in range(self.rows):
            for col in range(self.columns):
                T = np.eye(4)
                T[:3, 3] = (-depth / 2, (col - (self.columns - 1) / 2) * (w + b), self.floor_z_mm + row * (h + b))
                out.append(shelf @ T)
        return out


# --- from the cell description ----------------------------------------------------------------------------------------


def _level(pose: Pose, path: str) -> tuple[tuple[float, float, float], float]:
    """``pose``'s position and yaw; ValueError if it is tilted (the simulation stands things level on the table)."""
    roll, pitch, yaw = pose.rpy_deg
    if abs(roll) > _LEVEL_TOL_DEG or abs(pitch) > _LEVEL_TOL_DEG:
        raise ValueError(
            f"{path}: the simulated cell stands it level on the table (rpy = [0, 0, yaw]), got rpy {list(pose.rpy_deg)}"
        )
    return pose.xyz_mm, yaw


def _along_z(pose: Pose, path: str) -> float:
    """How far a tool centre point lies along the flange's z; ValueError if it is off the axis or turned."""
    x, y, z = pose.xyz_mm
    if x != 0.0 or y != 0.0 or any(a != 0.0 for a in pose.rpy_deg):
        raise ValueError(
            f"{path}: the simulated tools sit on the flange's axis, unturned (xyz = [0, 0, z], rpy = [0, 0, 0]), "
            f"got xyz {list(pose.xyz_mm)}, rpy {list(pose.rpy_deg)}"
        )
    return z


def _layout_fields(desc: CellDescription) -> dict[str, Any]:
    """The :class:`SimCellLayout` fields of a cell description (see :meth:`SimCellLayout.from_cell`)."""
    table = desc.table_top_z_mm
    out: dict[str, Any] = {"table_top_z_mm": table}
    for role in ("ur5", "ur3"):
        arm = desc.arms[role]
        if arm.model != role:
            raise ValueError(
                f"arms.{role}.model: the simulated cell has a {role.upper()} in the {role} role (the UR5 with the "
                f"gripper, the UR3 with the cup), got {arm.model!r}"
            )
        xyz, yaw = _level(arm.base, f"arms.{role}.base")
        if not xyz[2] > table:
            raise ValueError(
                f"arms.{role}.base.xyz[2]: the base stands on a riser above the table top "
                f"(table_top_z_mm = {table:g}), got {xyz[2]:g}"
            )
        out[f"{role}_base_xyz_mm"], out[f"{role}_base_yaw_deg"] = xyz, yaw
        out[f"{role}_home_joints"] = tuple(arm.home_rad)
    if desc.arms["ur5"].hand_eye is None:
        raise ValueError(
            "arms.ur5.hand_eye: missing: the simulated cell renders the UR5's wrist camera (its T_flange_cam)"
        )
    if desc.arms["ur3"].hand_eye is not None:
        raise ValueError("arms.ur3.hand_eye: the simulated cell has no camera on the UR3's wrist")
    out["wrist_camera"] = desc.arms["ur5"].hand_eye
    for role in ("cluttered", "uncluttered"):
        tote = desc.totes[role]
        xyz, yaw = _level(tote.pose, f"totes.{role}.pose")
        out[f"{role}_tote"] = ToteSpec(xyz, yaw, tote.inner_mm, tote.wall_mm)
    shelf = desc.shelf
    xyz, yaw = _level(shelf.pose, "shelf.pose")
    depth, width, height = shelf.bin_inner_mm
    out["shelf"] = ShelfSpec(
        origin_mm=xyz,
        bin_inner_mm=(width, depth, height),  # the simulation's order: across the opening first
        yaw_deg=yaw,
        rows=shelf.rows,
        columns=shelf.columns,
        board_mm=shelf.board_mm,
        floor_z_mm=shelf.floor_z_mm,
    )
    cam = desc.camera
    if not np.allclose(cam.pose.T[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-9):
        raise ValueError(
            "camera.pose: the simulated fixed camera looks straight down with the image x along world x "
            f"(rpy = [180, 0, 0]), got rpy {list(cam.pose.rpy_deg)}"
        )
    out["fixed_camera_mm"] = cam.pose.xyz_mm
    out["camera_intrinsics"] = cam.intrinsics.as_dict()
    gripper, suction = desc.tools.gripper, desc.tools.suction
    for name, tool, carrier in (("gripper", gripper, "ur5"), ("suction", suction, "ur3")):
        if tool.arm != carrier:
            raise ValueError(
                f"tools.{name}.arm: the simulated cell carries the {name} on the {carrier}, got {tool.arm!r}"
            )
    for role in ("ur5", "ur3"):
        m = desc.arms[role].motion
        # the simulated arm's trapezoid reaches full speed in the longer of the two ramps
        ramp_s = max(
            m.linear_speed_mm_s / m.linear_acceleration_mm_s2, m.joint_speed_rad_s / m.joint_acceleration_rad_s2
        )
        out[f"{role}_speeds"] = ArmSpeeds(m.linear_speed_mm_s, m.joint_speed_rad_s, m.joint_speed_rad_s, ramp_s)
    out["gripper"] = gripper.gripper_model
    out["gripper_tcp_mm"] = _along_z(gripper.tcp, "tools.gripper.tcp")
    out["suction_tcp_mm"] = _along_z(suction.tcp, "tools.suction.tcp")
    out["cup_radius_mm"] = suction.cup_radius_mm
    return out


# the defaults of SimCellLayout: the paper's cell, from the one place it is written down
_PAPER = _layout_fields(default_cell())


@dataclass(frozen=True)
class SimCellLayout:
    """Where everything stands in the simulated cell, world frame, mm and degrees; by default the paper's cell,
    :func:`robot.cell_spec.default_cell` (``robot/cells/paper.toml``), through :meth:`from_cell`.

    ``table_top_z_mm``: the table's top. ``*_base_xyz_mm``/``*_base_yaw_deg``: the UR5's and the UR3's DH base frames
    (joint 1 axis along z; each stands on a riser from the table up to its base). ``*_home_joints``: their home joints
    (rad). ``cluttered_tote``, ``uncluttered_tote``, ``shelf``: where they stand. ``gripper``: the Robotiq model on
    the UR5 (stroke, force and speed ranges, pads); ``gripper_tcp_mm``: its tool centre point (the pads' centre)
    along the flange's z; ``suction_tcp_mm``: the cup's lip along the UR3 flange's z, ``cup_radius_mm`` the lip
    circle the seal is sampled on. ``wrist_camera``: the UR5's wrist camera, ``T_flange_cam`` (OpenCV axes).
    ``fixed_camera_mm``: the camera above the cluttered tote, looking straight down, image x along world x, with
    ``camera_intrinsics`` (px). ``*_speeds``: each arm's speed limits, from the cell file's ``motion``.
    """

    table_top_z_mm: float = _PAPER["table_top_z_mm"]
    ur5_base_xyz_mm: tuple[float, float, float] = _PAPER["ur5_base_xyz_mm"]
    ur5_base_yaw_deg: float = _PAPER["ur5_base_yaw_deg"]
    ur3_base_xyz_mm: tuple[float, float, float] = _PAPER["ur3_base_xyz_mm"]
    ur3_base_yaw_deg: float = _PAPER["ur3_base_yaw_deg"]
    ur5_home_joints: tuple[float, ...] = _PAPER["ur5_home_joints"]
    ur3_home_joints: tuple[float, ...] = _PAPER["ur3_home_joints"]
    cluttered_tote: ToteSpec = _PAPER["cluttered_tote"]
    uncluttered_tote: ToteSpec = _PAPER["uncluttered_tote"]
    shelf: ShelfSpec = _PAPER["shelf"]
    gripper: GripperModel = _PAPER["gripper"]
    gripper_tcp_mm: float = _PAPER["gripper_tcp_mm"]
    suction_tcp_mm: float = _PAPER["suction_tcp_mm"]
    cup_radius_mm: float = _PAPER["cup_radius_mm"]
    wrist_camera: Pose = _PAPER["wrist_camera"]
    fixed_camera_mm: tuple[float, float, float] = _PAPER["fixed_camera_mm"]
    camera_intrinsics: Mapping[str, float] = field(default_factory=lambda: dict(_PAPER["camera_intrinsics"]))
    ur5_speeds: ArmSpeeds = _PAPER["ur5_speeds"]
    ur3_speeds: ArmSpeeds = _PAPER["ur3_speeds"]

    def __post_init__(self) -> None:
        for name in ("ur5_home_joints", "ur3_home_joints"):
            if len(getattr(self, name)) != 6:
                raise ValueError(f"{name}: expected 6 joint angles (rad), got {len(getattr(self, name))}")
        for name in ("gripper_tcp_mm", "suction_tcp_mm", "cup_radius_mm"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0 mm, got {getattr(self, name)}")
        if self.gripper not in GRIPPER_MODELS.values():
            raise ValueError(f"gripper: one of robot.robotiq.GRIPPER_MODELS, got {self.gripper!r}")
        pads_from = GRIPPER_PALM_MM + self.gripper.pad_mm[2] / 2
        if self.gripper_tcp_mm < pads_from:
            raise ValueError(
                f"gripper_tcp_mm: the pads' centre is at least {pads_from:g} mm out, got {self.gripper_tcp_mm}"
            )
        for tote in ("cluttered_tote", "uncluttered_tote"):
            if min(getattr(self, tote).inner_mm) <= 0:
                raise ValueError(f"{tote}.inner_mm: sizes must be > 0 mm, got {getattr(self, tote).inner_mm}")
        for arm in ("ur5", "ur3"):
            z = getattr(self, f"{arm}_base_xyz_mm")[2]
            if not z > self.table_top_z_mm:
                raise ValueError(f"{arm}_base_xyz_mm: above the table top ({self.table_top_z_mm:g} mm), got z = {z:g}")

    @classmethod
    def from_cell(cls, desc: CellDescription) -> SimCellLayout:
        """The simulated layout of a cell description: every field the simulation builds comes from ``desc``.

        Taken: the arms' bases (level, yaw only) and home joints, the UR5's hand-eye (its wrist camera), the totes
        and the shelf (level), the fixed camera (straight down) and its intrinsics, the table's height, the gripper's
        model and both tools' centre points (on the flange's axis) and the cup's radius. Not simulation concerns, so
        left to the real backends: the backends, the arms' moveJ / moveL speeds (the simulated arms take
        :class:`robot.arms.ArmSpeeds`), the URCap's port and position stops, the suction IO, the camera's depth
        range. ValueError naming the cell file's field for what the simulation cannot build."""
        return cls(**_layout_fields(desc))

    @property
    def T_world_ur5_base(self) -> NDArray[np.float64]:  # noqa: N802
        return pose_xyz_yaw(self.ur5_base_xyz_mm, self.ur5_base_yaw_deg)

    @property
    def T_world_ur3_base(self) -> NDArray[np.float64]:  # noqa: N802
        return pose_xyz_yaw(self.ur3_base_xyz_mm, self.ur3_base_yaw_deg)

    @property
    def T_flange_gripper(self) -> NDArray[np.float64]:  # noqa: N802
        """The gripper's TCP (between the pads' centres) in the UR5's flange frame; closing along its y."""
        T = np.eye(4)
        T[2, 3] = self.gripper_tcp_mm
        return T

    @property
    def T_flange_cup(self) -> NDArray[np.float64]:  # noqa: N802
        """The suction cup's lip centre in the UR3's flange frame; the cup sucks along its +z."""
        T = np.eye(4)
        T[2, 3] = self.suction_tcp_mm
        return T

    @property
    def T_flange_wrist_cam(self) -> NDArray[np.float64]:  # noqa: N802
        """The UR5's wrist camera in its flange frame (OpenCV axes)."""
        return self.wrist_camera.T


def sim_layout(desc: CellDescription) -> SimCellLayout:
    """The simulated layout of a cell description: :meth:`SimCellLayout.from_cell`."""
    return SimCellLayout.from_cell(desc)
