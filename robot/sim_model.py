"""The simulated dual-arm cell as an MJCF model: a table, the UR5 and UR3 links (capsules), the two tools, two totes,
a shelf of 6 bins, the products of a scene as free bodies, a fixed camera above the cluttered tote.

Units: millimetres and degrees in every record here; the MJCF is in metres (MuJoCo's unit), converted at this
boundary only. The world frame is synth's: origin at the centre of the cluttered tote's floor, z up, x along the
tote's length, so a scene's ``T_world_obj`` loads unchanged.

How the pieces move: each tool is a free body held by a stiff weld to a mocap target that the cell moves along the
arm's planned trajectory (a mocap body alone has no velocity for the contact solver, so a held object would be left
behind by friction); the gripper's fingers slide on joints of the tool body, coupled by an equality constraint and
driven by one force-limited position actuator; the suction cup pulls through an adhesion actuator. The arm links are
mocap capsules posed from forward kinematics, for pictures only: they collide with nothing.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from capture.kinematics import UR3, UR5, URModel, joint_frames
from robot.cell_boxes import CellBox, link_radii_mm, shelf_boxes, table_box, tote_boxes
from robot.robotiq import GripperModel
from robot.sim_layout import GRIPPER_PALM_MM, ShelfSpec, SimCellLayout, ToteSpec, pose_xyz_yaw
from synth.physics import DENSITY_KG_M3
from synth.views import SR300

MM = 1000.0
# the physics step: 4 ms keeps the welds (their time constant held at two steps) and the finger drive stable at
# half the cost of 2 ms; the cell's pick figures (python -m robot.sim_trials --timestep 0.002 / 0.004: boxes and
# cylinders 100/100 with both, the suction on a lying cylinder's wall 97 → 94 of 100) and a ten-scene replay of
# the active method on ground truth (34 of 45 → 35 of 41 trials placed, retries included, 117 → 98 s) hardly move
TIMESTEP_S = 0.004
# MuJoCo's friction is a soft constraint: a product held well below its friction limit still creeps, and over a
# carry of a few seconds a cylinder pinched across its diameter turned out of the fingers (replayed: 2° then 10° a
# second, no other contact). The noslip pass after each step removes that creep; slipping where friction is
# exceeded stays (a 10-scene A/B of the active method on ground truth: 26 → 31 of 44 placed, +5% time).
NOSLIP_ITERATIONS = 3

# collision bits (contype / conaffinity): the static cell, products, tools. Products touch everything, tools touch
# products and the static cell, the static cell touches nothing by itself; the arm links have both set to 0.
ENV_BIT, PRODUCT_BIT, TOOL_BIT = 1, 2, 4
# geom groups: products alone in group 2, so the suction cup's rays see only products
PRODUCT_GROUP = 2


@dataclass(frozen=True)
class SimProduct:
    """A product in the tote: ``shape`` "box" (``size_mm`` keys ``width``, ``depth``, ``height``: along the object's
    x, y, z) or "cylinder" (``radius``, ``height``: axis along z), centred on its frame ``T_world_obj`` (mm), as
    synth's scenes store them. ``friction``: sliding friction against anything; mass from the size at
    ``density_kg_m3`` (light packaging)."""

    instance: int
    slug: str
    shape: str
    size_mm: Mapping[str, float]
    T_world_obj: NDArray[np.float64]
    friction: float = 0.6
    density_kg_m3: float = DENSITY_KG_M3

    def __post_init__(self) -> None:
        where = f"product {self.instance} ({self.slug})"
        keys = {"box": ("width", "depth", "height"), "cylinder": ("radius", "height")}.get(self.shape)
        if keys is None:
            raise ValueError(f"{where}: shape must be 'box' or 'cylinder', got {self.shape!r}")
        for k in keys:
            v = self.size_mm.get(k)
            if v is None or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{where}: size_mm.{k} must be a size > 0 mm, got {v}")
        T = np.asarray(self.T_world_obj, np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"{where}: T_world_obj must be a finite 4×4 pose (mm), got shape {T.shape}")
        if not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6) or abs(np.linalg.det(T[:3, :3]) - 1) > 1e-6:
            raise ValueError(f"{where}: T_world_obj's rotation is not a rotation")
        if not (self.friction > 0 and self.density_kg_m3 > 0):
            raise ValueError(f"{where}: friction and density_kg_m3 must be > 0")

    @property
    def mass_kg(self) -> float:
        return product_mass_kg(self.shape, self.size_mm, self.density_kg_m3)


def products_from_scene(
    objects: Iterable[Any], sizes: Mapping[str, tuple[str, Mapping[str, float]]]
) -> list[SimProduct]:
    """Products of a stored scene: ``objects`` with ``slug``, ``instance`` and ``T_world_obj`` (a 4×4 array or nested
    list, mm), as synth's ``SceneObject`` and labeling's ``ObjectRecord`` have them; ``sizes``: slug → (shape,
    size_mm) from the catalogue."""
    out = []
    for o in objects:
        if o.slug not in sizes:
            raise ValueError(f"objects: instance {o.instance} is product {o.slug!r}, which sizes does not list")
        shape, size = sizes[o.slug]
        out.append(SimProduct(int(o.instance), o.slug, shape, dict(size), np.asarray(o.T_world_obj, np.float64)))
    return out


def product_mass_kg(shape: str, size_mm: Mapping[str, float], density_kg_m3: float = DENSITY_KG_M3) -> float:
    """The mass (kg) of a solid box or cylinder of ``size_mm`` at ``density_kg_m3``."""
    if shape == "box":
        volume_mm3 = size_mm["width"] * size_mm["depth"] * size_mm["height"]
    else:
        volume_mm3 = math.pi * size_mm["radius"] ** 2 * size_mm["height"]
    return volume_mm3 * 1e-9 * density_kg_m3


def _v(values: Sequence[float] | NDArray[np.float64], scale: float = 1 / MM) -> str:
    return " ".join(f"{float(x) * scale:.6g}" for x in values)


def quat_of(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """MuJoCo's (w, x, y, z) quaternion of a 3×3 rotation."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, np.float64).reshape(-1))
    return q


def _posquat(T: NDArray[np.float64]) -> str:
    return f'pos="{_v(T[:3, 3])}" quat="{_v(quat_of(T[:3, :3]), 1.0)}"'


def _box(name: str, half_mm: Sequence[float], T: NDArray[np.float64], rgba: str, extra: str = "") -> str:
    return f'<geom name="{name}" type="box" size="{_v(half_mm)}" {_posquat(T)} rgba="{rgba}" {extra}/>'


ENV = f'contype="{ENV_BIT}" conaffinity="0" group="0"'
TOTE_RGBA = "0.15 0.35 0.8 1"
SHELF_RGBA = "0.75 0.6 0.4 1"


def _boxes(boxes: Sequence[CellBox], prefix: str, rgba: str) -> str:
    return "".join(_box(f"{prefix}_{i}", b.half_mm, b.T_world_box, rgba, ENV) for i, b in enumerate(boxes))


def look_at(eye_mm: NDArray[np.float64], target_mm: NDArray[np.float64]) -> str:
    """MuJoCo ``xyaxes`` of a camera at ``eye_mm`` looking at ``target_mm`` (world, z up): x right, y up."""
    f = (target_mm - eye_mm) / np.linalg.norm(target_mm - eye_mm)
    right = np.cross(f, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, f)
    return " ".join(f"{v:.4f}" for v in (*right, *up))


def _shelf_camera(shelf: ShelfSpec) -> str:
    """The "shelf" camera: in front of the shelf and to one side, looking at its bins (where the places land)."""
    w, _, h = shelf.bin_inner_mm
    S = pose_xyz_yaw(shelf.origin_mm, shelf.yaw_deg)
    target = (S @ np.array([-60.0, 0.0, shelf.floor_z_mm + shelf.rows * (h + shelf.board_mm) / 2, 1.0]))[:3]
    eye = (S @ np.array([900.0, -0.9 * shelf.columns * w, 650.0, 1.0]))[:3]
    return f'<camera name="shelf" pos="{_v(eye)}" xyaxes="{look_at(eye, target)}" fovy="45"/>'


def _arm_links(prefix: str, model: URModel) -> str:
    """Mocap capsules, one per DH link: link i runs from frame i-1's origin to frame i's, a segment fixed in frame
    i (see :func:`link_segments`), so each is one body posed at ``T_world_i``."""
    radii = [r / MM for r in link_radii_mm(model)]
    half = 0.5 * model.d_mm[0] / MM
    out = [
        f'<body name="{prefix}_link0" mocap="true"><geom type="cylinder" size="{radii[0] * 1.1} {half}" '
        f'pos="0 0 {half}" rgba="0.5 0.5 0.55 1" contype="0" conaffinity="0" group="1"/></body>'
    ]
    for i, ((a, b), r) in enumerate(zip(link_segments(model), radii, strict=True), start=1):
        out.append(
            f'<body name="{prefix}_link{i}" mocap="true"><geom type="capsule" size="{r}" '
            f'fromto="{_v(a)} {_v(b)}" rgba="0.7 0.72 0.75 1" contype="0" conaffinity="0" group="1"/></body>'
        )
    return "".join(out)


def link_segments(model: URModel) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """For each DH frame i = 1..6: the link from frame i-1's origin to frame i's origin, in frame i (mm). The
    segment is constant: frame i-1's origin in frame i is ``-Rx(α)ᵀ (a, 0, d)`` whatever joint i's angle."""
    out = []
    for d, a, alpha in zip(model.d_mm, model.a_mm, model.alpha_rad, strict=True):
        ca, sa = math.cos(alpha), math.sin(alpha)
        # R = Rz(θ) Rx(α), p = Rz(θ) (a, 0, d): origin_{i-1} in frame i = -Rᵀ p = -Rx(α)ᵀ (a, 0, d)
        p = np.array([a, 0.0, d])
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
        out.append((-Rx.T @ p, np.zeros(3)))
    return out


def _gripper(
    T_world_tool: NDArray[np.float64], model: GripperModel, tcp_mm: float, T_flange_cam: NDArray[np.float64]
) -> str:
    """The gripper's body: a palm from the flange face down to :data:`GRIPPER_PALM_MM`, wide enough to carry the
    open fingers; two fingers sliding along its y, each a link down from the palm and a pad centred at the TCP
    (``model``'s pads, its stroke); the wrist camera at ``T_flange_cam`` (OpenCV axes)."""
    px, py, pz = model.pad_mm
    pad_z = tcp_mm
    tool = f'contype="{TOOL_BIT}" conaffinity="{ENV_BIT}" group="1"'
    link_len = pad_z - pz / 2 - GRIPPER_PALM_MM
    finger = (
        '<body name="{side}_finger" pos="0 0 0" gravcomp="1">'
        '<joint name="{side}_slide" type="slide" axis="0 {sign} 0" range="0 {stroke}" damping="2" armature="0.01"/>'
        # condim 4: the pads resist turning about the closing axis (torsional friction), as rubber pads do; without
        # it a product pivots in the grip when the wrist turns it to face a bin
        '<geom name="{side}_pad" type="box" size="{pads}" pos="0 {sign_y} {pad_zm}" friction="1.2 0.02 0.001" '
        'condim="4" rgba="0.15 0.15 0.15 1" mass="0.05" {tool}/>'
        '<geom name="{side}_link" type="box" size="{links}" pos="0 {sign_yl} {link_zm}" rgba="0.3 0.3 0.3 1" '
        'mass="0.05" {tool}/>'
        "</body>"
    )
    fingers = "".join(
        finger.format(
            side=side,
            sign=sign,
            stroke=model.stroke_mm / 2 / MM,
            pads=_v((px / 2, py / 2, pz / 2)),
            sign_y=sign * py / 2 / MM,
            pad_zm=pad_z / MM,
            links=_v((px / 2, py / 2, link_len / 2)),
            sign_yl=sign * (py / 2 + 2.0) / MM,
            link_zm=(GRIPPER_PALM_MM + link_len / 2) / MM,
            tool=tool,
        )
        for side, sign in (("left", 1), ("right", -1))
    )
    cam_R = T_flange_cam[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # OpenCV (z forward, y down) → MuJoCo (−z, y up)
    palm_half_y = model.stroke_mm / 2 + py + 2.0  # over the fingers fully open
    cam = (
        f'<camera name="wrist" pos="{_v(T_flange_cam[:3, 3])}" quat="{_v(quat_of(cam_R), 1.0)}" '
        f'fovy="{fovy_deg(SR300):.4f}"/>'
    )
    return (
        f'<body name="ur5_target" mocap="true" {_posquat(T_world_tool)}/>'
        f'<body name="ur5_tool" {_posquat(T_world_tool)} gravcomp="1"><freejoint name="ur5_tool_free"/>'
        f'<geom name="gripper_palm" type="box" size="{_v((35.0, palm_half_y, GRIPPER_PALM_MM / 2))}" '
        f'pos="0 0 {GRIPPER_PALM_MM / 2 / MM}" rgba="0.2 0.2 0.22 1" mass="0.8" {tool}/>'
        f"{cam}{fingers}</body>"
    )


def _suction(T_world_tool: NDArray[np.float64], tcp_mm: float, cup_radius_mm: float) -> str:
    tool = f'contype="{TOOL_BIT}" conaffinity="{ENV_BIT}" group="1"'
    shaft = tcp_mm - 20.0
    # the lip seals on a circle (rays, see robot.sim_tools); what touches is a square pad inscribed in it: box-box
    # contacts give several points, so a held face stays flat on the cup
    half = cup_radius_mm / math.sqrt(2.0)
    # condim 6: a sealed lip holds the surface all round, so the held object neither twists nor rolls on the cup
    # until the torque passes about the normal force times the cup's diameter (torsional and rolling friction, in
    # metres); a pad without it lets a lying cylinder roll off its top line at the first swing of the lift (a cup
    # 3° off that line held 0 of 8 lifts, 7 of 8 with it; 20° off still 0 of 8: the press pushes the cylinder away)
    lip = 2 * cup_radius_mm / MM
    return (
        f'<body name="ur3_target" mocap="true" {_posquat(T_world_tool)}/>'
        f'<body name="ur3_tool" {_posquat(T_world_tool)} gravcomp="1"><freejoint name="ur3_tool_free"/>'
        f'<geom name="suction_shaft" type="cylinder" size="{8.0 / MM} {shaft / 2 / MM}" pos="0 0 {shaft / 2 / MM}" '
        f'rgba="0.6 0.6 0.62 1" mass="0.3" {tool}/>'
        f'<geom name="suction_bellows" type="cylinder" size="{cup_radius_mm / MM} {7.5 / MM}" '
        f'pos="0 0 {(shaft + 7.5) / MM}" rgba="0.1 0.1 0.1 1" mass="0.02" contype="0" conaffinity="0" group="1"/>'
        f'<geom name="suction_cup" type="box" size="{_v((half, half, 2.5))}" pos="0 0 {(tcp_mm - 2.5) / MM}" '
        f'rgba="0.1 0.1 0.1 1" mass="0.02" friction="1.0 {lip} {lip}" condim="6" {tool}/>'
        "</body>"
    )


def _product(p: SimProduct) -> str:
    s = p.size_mm
    if p.shape == "box":
        size = _v((s["width"] / 2, s["depth"] / 2, s["height"] / 2))
    else:
        size = _v((s["radius"], s["height"] / 2))
    # a stable colour per slug, for pictures
    h = sum(ord(c) * 31**i for i, c in enumerate(p.slug)) % 997 / 997
    rgba = f"{0.5 + 0.4 * math.sin(6.283 * h):.3f} {0.5 + 0.4 * math.sin(6.283 * h + 2.1):.3f} 0.3 1"
    return (
        f'<body name="obj{p.instance}" {_posquat(np.asarray(p.T_world_obj))}><freejoint/>'
        f'<geom name="obj{p.instance}" type="{p.shape}" size="{size}" mass="{p.mass_kg:.6g}" '
        f'friction="{p.friction} 0.01 0.001" rgba="{rgba}" contype="{PRODUCT_BIT}" '
        f'conaffinity="{ENV_BIT | PRODUCT_BIT | TOOL_BIT}" group="{PRODUCT_GROUP}"/></body>'
    )


def fovy_deg(intrinsics: Mapping[str, float]) -> float:
    """The vertical field of view (deg) of pinhole intrinsics (px)."""
    return math.degrees(2.0 * math.atan(0.5 * float(intrinsics["height"]) / float(intrinsics["fy"])))


def tool_home_poses(layout: SimCellLayout) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``T_world_tool`` of the gripper and of the cup at the arms' home joints (mm)."""
    T5 = layout.T_world_ur5_base @ joint_frames(np.array(layout.ur5_home_joints), model=UR5)[-1]
    T3 = layout.T_world_ur3_base @ joint_frames(np.array(layout.ur3_home_joints), model=UR3)[-1]
    return T5, T3


def build_mjcf(
    layout: SimCellLayout, products: Sequence[SimProduct], timestep_s: float = TIMESTEP_S, *, sleep: bool = True
) -> str:
    """The MJCF (metres) of the cell with ``products`` placed where their ``T_world_obj`` says, stepped every
    ``timestep_s`` (4 ms by default, :data:`TIMESTEP_S`; 0.5 to 4 ms).

    ``sleep``: MuJoCo's island sleeping, on by default. A product that has come to rest (every speed under the
    option's ``sleep_tolerance``, 1 mm/s) is no longer integrated nor collided until a contact with a moving body,
    a force applied to it (:meth:`robot.sim_cell.SimCell.push`) or a constraint wakes it: the clutter a trial is
    not touching costs nothing, which halves a trial's physics. Off, every body is stepped every step."""
    if not 0.0005 <= timestep_s <= 0.004:
        raise ValueError(f"timestep_s: between 0.0005 and 0.004 s, got {timestep_s}")
    seen: set[int] = set()
    for p in products:
        if p.instance in seen:
            raise ValueError(f"products: instance {p.instance} appears twice")
        seen.add(p.instance)
    T5, T3 = tool_home_poses(layout)
    flags = '<flag sleep="enable"/>' if sleep else ""
    cam = layout.fixed_camera_mm
    top = table_box(layout)
    table = _box("table", top.half_mm, top.T_world_box, "0.82 0.82 0.8 1", ENV)
    risers = "".join(  # the plates the bases stand on, from the table up to the base frames
        f'<geom name="{name}_riser" type="cylinder" size="{radius} {(xyz[2] - layout.table_top_z_mm) / 2 / MM}" '
        f'pos="{_v((xyz[0], xyz[1], (xyz[2] + layout.table_top_z_mm) / 2))}" rgba="0.35 0.35 0.38 1" {ENV}/>'
        for name, xyz, radius in (("ur5", layout.ur5_base_xyz_mm, 0.08), ("ur3", layout.ur3_base_xyz_mm, 0.065))
    )
    arms = "".join(
        f'<body name="{name}_base" {_posquat(T)}/>{_arm_links(name, model)}'
        for name, model, T in (("ur5", UR5, layout.T_world_ur5_base), ("ur3", UR3, layout.T_world_ur3_base))
    )
    g = layout.gripper  # named in the model (custom text "gripper_model"): robot.sim_tools.SimGripper reads it
    return f"""<mujoco model="textpnp_cell">
<compiler angle="radian" autolimits="true"/>
<option timestep="{timestep_s}" integrator="implicitfast" iterations="30" ls_iterations="10"
 noslip_iterations="{NOSLIP_ITERATIONS}">{flags}</option>
<visual><global offwidth="1280" offheight="960"/><quality shadowsize="2048"/></visual>
<default><geom friction="0.6 0.01 0.001" condim="3" solref="0.01 1"/></default>
<custom><text name="gripper_model" data="{g.name}"/></custom>
<worldbody>
<light name="sun" pos="0 0.2 2.5" dir="0 -0.1 -1" directional="true" diffuse="0.8 0.8 0.8"/>
<light name="fill" pos="1 -1 1.5" dir="-0.5 0.5 -0.7" diffuse="0.3 0.3 0.3"/>
{table}{risers}{_boxes(tote_boxes("", layout.cluttered_tote), "cluttered_tote", TOTE_RGBA)}
{_boxes(tote_boxes("", layout.uncluttered_tote), "uncluttered_tote", TOTE_RGBA)}
{_boxes(shelf_boxes(layout.shelf), "shelf", SHELF_RGBA)}
<camera name="fixed" pos="{_v(cam)}" xyaxes="1 0 0 0 1 0" fovy="{fovy_deg(layout.camera_intrinsics):.4f}"/>
<camera name="overview" pos="1.1 -0.75 1.0" xyaxes="0.637 0.771 0 -0.414 0.342 0.843" fovy="55"/>
{_shelf_camera(layout.shelf)}
{arms}
{_gripper(T5, g, layout.gripper_tcp_mm, layout.T_flange_wrist_cam)}
{_suction(T3, layout.suction_tcp_mm, layout.cup_radius_mm)}
{"".join(_product(p) for p in products)}
</worldbody>
<equality>
<weld name="ur5_weld" body1="ur5_target" body2="ur5_tool" solref="0.004 1"/>
<weld name="ur3_weld" body1="ur3_target" body2="ur3_tool" solref="0.004 1"/>
<joint name="finger_coupling" joint1="right_slide" joint2="left_slide" polycoef="0 1 0 0 0" solref="0.004 1"/>
</equality>
<actuator>
<position name="fingers" joint="left_slide" kp="6000" kv="60" ctrlrange="0 {g.stroke_mm / 2 / MM}"
 forcerange="-{g.force_n[1]} {g.force_n[1]}"/>
<adhesion name="vacuum" body="ur3_tool" ctrlrange="0 1" gain="40"/>
</actuator>
</mujoco>"""


__all__ = [
    "ENV_BIT",
    "GRIPPER_PALM_MM",
    "MM",
    "PRODUCT_BIT",
    "PRODUCT_GROUP",
    "TIMESTEP_S",
    "TOOL_BIT",
    "ShelfSpec",
    "SimCellLayout",
    "SimProduct",
    "ToteSpec",
    "build_mjcf",
    "fovy_deg",
    "link_segments",
    "pose_xyz_yaw",
    "product_mass_kg",
    "products_from_scene",
    "quat_of",
    "tool_home_poses",
]
