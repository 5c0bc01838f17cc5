"""The records of a cell description (where the arms, the camera, the totes and the shelf stand, which tools sit on
which arm) and the paper's cell, :func:`default_cell`. Reading and writing the TOML file is :mod:`robot.cell_file`;
the format with a full example is in ``docs/robot-cell.md``; the simulated cell is built from these records by
:meth:`robot.sim_layout.SimCellLayout.from_cell`.

Frames and units: the world frame is the cluttered tote's floor centre, z up, x along the tote's length (synth's world
frame, so a scene's ``T_world_obj`` loads unchanged). Lengths are millimetres; a pose is written ``{ xyz = [x, y, z],
rpy = [roll, pitch, yaw] }`` — millimetres and degrees, the rotation ``Rz(yaw) · Ry(pitch) · Rx(roll)`` (fixed axes
x, then y, then z, as URDF's ``rpy``) — and is a :class:`Pose`, whose :attr:`Pose.T` is the 4×4 ``T_parent_child``.
Joint angles are radians (as URScript's ``movej`` takes them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from capture.hardware import Intrinsics
from robot.robotiq import CLOSED_COUNTS, DEFAULT_GRIPPER_MODEL, OPEN_COUNTS, GripperModel, gripper_model
from synth.views import SR300

ARM_ROLES = ("ur5", "ur3")  # the UR5 carries the two-finger gripper and the wrist camera, the UR3 the suction cup
TOTE_ROLES = ("cluttered", "uncluttered")
SIM = "sim"
Vec3 = tuple[float, float, float]
# capture's home: shoulder up, elbow up, tool pointing down (capture.cell.HOME_JOINTS_RAD)
DEFAULT_HOME_RAD = (math.pi, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)


@dataclass(frozen=True)
class Pose:
    """A rigid transform as written in the file: ``xyz_mm`` and ``rpy_deg`` (see the module's docstring)."""

    xyz_mm: Vec3 = (0.0, 0.0, 0.0)
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)

    @property
    def T(self) -> NDArray[np.float64]:  # noqa: N802 (a transform)
        """The 4×4 homogeneous matrix (mm)."""
        r, p, y = (math.radians(a) for a in self.rpy_deg)
        cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
        T = np.eye(4)
        T[:3, :3] = [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
        T[:3, 3] = self.xyz_mm
        return T

    @classmethod
    def from_matrix(cls, T: NDArray[np.float64]) -> Pose:
        """The pose of a 4×4 rigid transform (mm), e.g. a hand-eye calibration's result, to write into a file."""
        R = np.asarray(T, np.float64)[:3, :3]
        pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
        if abs(R[2, 0]) < 1.0 - 1e-9:
            roll, yaw = math.atan2(R[2, 1], R[2, 2]), math.atan2(R[1, 0], R[0, 0])
        else:  # gimbal lock: only roll - yaw (or roll + yaw) is defined; put it all in yaw
            roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
        xyz = tuple(float(v) for v in np.asarray(T)[:3, 3])
        return cls(xyz, tuple(math.degrees(a) for a in (roll, pitch, yaw)))  # type: ignore[arg-type]


@dataclass(frozen=True)
class Motion:
    """moveJ / moveL speeds and accelerations the real arm is driven with (rad/s, rad/s², mm/s, mm/s²)."""

    # pick-and-place speeds well inside a UR5's limits (3.15 rad/s): 60°/s joints, 250 mm/s tool
    joint_speed_rad_s: float = 1.05
    joint_acceleration_rad_s2: float = 3.0
    linear_speed_mm_s: float = 250.0
    linear_acceleration_mm_s2: float = 1200.0


@dataclass(frozen=True)
class ArmSpec:
    """One arm: ``model`` ``"ur5"`` / ``"ur3"``; ``base`` is ``T_world_base`` (the DH base frame of
    :mod:`capture.kinematics`); ``backend`` ``"sim"`` or ``"ur-rtde://HOST"``; ``home_rad`` its home joints (rad);
    ``hand_eye`` the wrist camera's ``T_flange_cam`` (OpenCV axes) if it carries one."""

    model: str
    base: Pose
    backend: str = SIM
    motion: Motion = field(default_factory=Motion)
    home_rad: tuple[float, ...] = DEFAULT_HOME_RAD
    hand_eye: Pose | None = None

    @property
    def T_world_base(self) -> NDArray[np.float64]:  # noqa: N802 (frames in names)
        return self.base.T

    @property
    def host(self) -> str | None:
        """The controller's address of a real arm, None for a simulated one."""
        # imported here: capture.backends pulls in the real drivers, which the records do not need
        from capture.backends import arm_host

        return None if self.backend == SIM else arm_host(self.backend)

    @property
    def home_joints(self) -> NDArray[np.float64]:
        return np.array(self.home_rad, np.float64)


@dataclass(frozen=True)
class CameraSpec:
    """The fixed camera above the cluttered tote: ``pose`` is ``T_world_cam`` (OpenCV axes: z along the view, y down
    the image); ``backend`` ``"sim"``, ``"realsense"`` or ``"realsense:SERIAL"``; ``depth_range_mm`` what it
    measures."""

    pose: Pose
    intrinsics: Intrinsics
    backend: str = SIM
    depth_range_mm: tuple[float, float] = (200.0, 1500.0)

    @property
    def T_world_cam(self) -> NDArray[np.float64]:  # noqa: N802 (frames in names)
        return self.pose.T


@dataclass(frozen=True)
class BoxSpec:
    """A tote: ``pose`` is ``T_world_tote`` (origin at the floor's centre, z up, x along the length); ``inner_mm``
    the inner length, width, height; ``wall_mm`` the walls' (and the floor's) thickness."""

    pose: Pose
    inner_mm: Vec3 = (400.0, 300.0, 150.0)
    wall_mm: float = 8.0


@dataclass(frozen=True)
class BinSpec:
    """A shelf bin: ``pose`` is ``T_world_bin`` (origin at the centre of the bin's floor, x out of the opening toward
    the arm, z up); ``inner_mm`` its depth (along x), width, height."""

    name: str
    pose: Pose
    inner_mm: Vec3

    @property
    def opening(self) -> NDArray[np.float64]:
        """The unit vector (world) out of the bin's opening: where a placed brand name must face."""
        return self.pose.T[:3, 0].copy()


@dataclass(frozen=True)
class ShelfSpec:
    """The shelf: ``rows`` × ``columns`` equal open bins between boards (the paper's: 2 × 3). ``pose`` is
    ``T_world_shelf``: origin at the centre of the shelf's front bottom edge, x out of the bins' openings, z up.
    ``bin_inner_mm``: each bin's inner depth (along x), width, height; the boards ``board_mm`` thick; the bottom row's
    floor ``floor_z_mm`` above the origin. Bins are named by row from the bottom (A, B, …) and by column along the
    shelf's +y (1, 2, …): ``A1`` is the bottom bin at the shelf's −y end."""

    pose: Pose
    rows: int = 2
    columns: int = 3
    bin_inner_mm: Vec3 = (220.0, 200.0, 230.0)
    board_mm: float = 12.0
    floor_z_mm: float = 60.0

    @property
    def bins(self) -> tuple[BinSpec, ...]:
        """Every bin, row by row from the bottom, columns along +y; each turned as the shelf is."""
        depth, width, height = self.bin_inner_mm
        pitch_y, pitch_z = width + self.board_mm, height + self.board_mm
        T_world_shelf = self.pose.T
        out = []
        for row in range(self.rows):
            for col in range(self.columns):
                local = (-depth / 2, (col - (self.columns - 1) / 2) * pitch_y, self.floor_z_mm + row * pitch_z, 1.0)
                x, y, z = (float(v) for v in (T_world_shelf @ np.array(local))[:3])
                name = f"{chr(ord('A') + row)}{col + 1}"
                out.append(BinSpec(name, Pose((x, y, z), self.pose.rpy_deg), self.bin_inner_mm))
        return tuple(out)

    def bin(self, name: str) -> BinSpec:
        for b in self.bins:
            if b.name == name:
                return b
        raise KeyError(f"shelf: no bin {name!r} (bins: {', '.join(b.name for b in self.bins)})")


@dataclass(frozen=True)
class GripperSpec:
    """The two-finger gripper on ``arm``: ``model`` the Robotiq 2F it is (``"2f-140"``, ``"2f-85"``: the stroke, force
    and speed ranges, pads, see :data:`robot.robotiq.GRIPPER_MODELS`); ``tcp`` is ``T_flange_tcp`` (the centre
    between the pads, z along the approach, the fingers closing along y); ``port`` the URCap's socket;
    ``open_counts`` / ``closed_counts`` the position register's stops (:class:`robot.robotiq.Stroke`)."""

    arm: str = "ur5"
    model: str = DEFAULT_GRIPPER_MODEL
    tcp: Pose = Pose((0.0, 0.0, 145.0))
    port: int = 63352
    open_counts: int = OPEN_COUNTS
    closed_counts: int = CLOSED_COUNTS

    @property
    def gripper_model(self) -> GripperModel:
        return gripper_model(self.model)

    @property
    def stroke_mm(self) -> float:
        """The opening between the pads fully open (mm)."""
        return self.gripper_model.stroke_mm


@dataclass(frozen=True)
class SuctionSpec:
    """The suction cup on ``arm``: ``tcp`` is ``T_flange_tcp`` (the centre of the cup's lip, z out of the cup);
    ``cup_radius_mm``; the valve on standard digital ``output``; the sensor on standard ``analog_input`` (volts
    scaled by ``volts_atmosphere`` → 0, ``volts_full_vacuum`` → 1) or a switch on ``digital_input`` (one of them)."""

    arm: str = "ur3"
    tcp: Pose = Pose((0.0, 0.0, 120.0))
    cup_radius_mm: float = 15.0
    output: int = 0
    analog_input: int | None = 0
    digital_input: int | None = None
    volts_atmosphere: float = 1.0
    volts_full_vacuum: float = 5.0


@dataclass(frozen=True)
class ToolsSpec:
    gripper: GripperSpec = field(default_factory=GripperSpec)
    suction: SuctionSpec = field(default_factory=SuctionSpec)


@dataclass(frozen=True)
class CellDescription:
    """A whole cell: ``arms`` by role (``"ur5"``, ``"ur3"``), ``totes`` by role (``"cluttered"``,
    ``"uncluttered"``), the fixed ``camera``, the ``shelf``, the ``tools``, and the top of the table everything
    stands on (``table_top_z_mm``, world z)."""

    name: str
    arms: dict[str, ArmSpec]
    camera: CameraSpec
    totes: dict[str, BoxSpec]
    shelf: ShelfSpec
    tools: ToolsSpec = field(default_factory=ToolsSpec)
    table_top_z_mm: float = -8.0
    # a real cell's camera over the uncluttered tote, where the active method looks at what it set down (the
    # simulation renders that view without one)
    uncluttered_camera: CameraSpec | None = None


# --- the paper's cell -------------------------------------------------------------------------------------------------


def default_cell() -> CellDescription:
    """The paper's cell (Section III), the one the simulation runs by default: the UR3 (suction) and the UR5
    (two-finger, Robotiq 2F-140) on 100 mm risers 1000 mm apart on one table, facing each other across the cluttered
    tote (at the world origin, its floor on the table); the uncluttered tote (200 × 300 × 100 mm) 330 mm along +x,
    where both reach its centre; a shelf of 2 × 3 bins beside the UR5 opening toward +x; the fixed camera 700 mm above
    the cluttered tote looking straight down with the SR300's intrinsics (:data:`synth.views.SR300`); the SR300 on
    the UR5's wrist (capture's nominal hand-eye, ``capture.cell.DEFAULT_T_FLANGE_CAM``)."""
    return CellDescription(
        name="paper",
        arms={
            # the UR5 (850 mm reach) 670 mm from the cluttered tote's centre, the UR3 (500 mm) 330 mm: each reaches
            # the whole tote; home: tool down, elbow up, the flange 250 mm out and 450 mm up (UR5), 180 mm out and
            # 300 mm up (UR3) in the base frame, out of the fixed camera's view of the cluttered tote
            "ur5": ArmSpec(
                "ur5",
                Pose((0.0, 670.0, 100.0), (0.0, 0.0, -90.0)),
                home_rad=(2.690, -2.198, 1.943, -1.316, -1.571, -2.023),
                hand_eye=Pose((0.0, 75.0, 45.0)),
            ),
            "ur3": ArmSpec(
                "ur3",
                Pose((0.0, -330.0, 100.0), (0.0, 0.0, 90.0)),
                home_rad=(2.468, -2.255, 2.061, -1.377, -1.571, -2.245),
            ),
        },
        camera=CameraSpec(
            Pose((0.0, 0.0, 700.0), (180.0, 0.0, 0.0)),
            Intrinsics(SR300["fx"], SR300["fy"], SR300["cx"], SR300["cy"], int(SR300["width"]), int(SR300["height"])),
        ),
        totes={
            "cluttered": BoxSpec(Pose()),
            "uncluttered": BoxSpec(Pose((330.0, 0.0, 0.0)), (200.0, 300.0, 100.0)),
        },
        shelf=ShelfSpec(Pose((-700.0, 670.0, -8.0))),
        tools=ToolsSpec(GripperSpec(tcp=Pose((0.0, 0.0, 145.0))), SuctionSpec(tcp=Pose((0.0, 0.0, 120.0)))),
        table_top_z_mm=-8.0,
    )
