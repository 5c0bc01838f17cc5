"""The cell description file: where the arms, the camera, the totes and the shelf stand, and the tools' models,
offsets and IO, so that one program runs a simulated or a real cell. TOML (read with the standard library's
``tomllib``), parsed into the frozen records of :mod:`robot.cell_spec` (importable from here too); the format with a
full example is in ``docs/robot-cell.md``; the paper's cell is :func:`default_cell`, written out as
``robot/cells/paper.toml``.

Frames and units (see :mod:`robot.cell_spec`): the world frame is the cluttered tote's floor centre, z up; lengths in
millimetres, poses ``{ xyz = [x, y, z], rpy = [roll, pitch, yaw] }`` in millimetres and degrees, joint angles in
radians.

Every value is checked on loading; an error is a ValueError whose message starts with the field's path
(``arms.ur5.base.xyz: …``); a key the format does not know is refused by name.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from capture.backends import arm_host, camera_spec
from capture.hardware import Intrinsics
from capture.kinematics import MODELS
from robot.cell_file_write import FORMAT_VERSION, dump_cell, save_cell, save_cell_text
from robot.cell_spec import (
    ARM_ROLES,
    DEFAULT_HOME_RAD,
    SIM,
    TOTE_ROLES,
    ArmSpec,
    BinSpec,
    BoxSpec,
    CameraSpec,
    CellDescription,
    GripperSpec,
    Motion,
    Pose,
    ShelfSpec,
    SuctionSpec,
    ToolsSpec,
    Vec3,
    default_cell,
)
from robot.robotiq import GRIPPER_MODELS

MAX_ROWS = 26  # bins are named by a row letter
TOP_KEYS = ("arms", "camera", "name", "shelf", "table_top_z_mm", "tools", "totes", "uncluttered_camera", "version")

__all__ = [
    "ARM_ROLES",
    "FORMAT_VERSION",
    "SIM",
    "TOTE_ROLES",
    "ArmSpec",
    "BinSpec",
    "BoxSpec",
    "CameraSpec",
    "CellDescription",
    "GripperSpec",
    "Motion",
    "Pose",
    "ShelfSpec",
    "SuctionSpec",
    "ToolsSpec",
    "Vec3",
    "default_cell",
    "dump_cell",
    "load_cell",
    "paper_cell_text",
    "parse_cell",
    "read_cell",
    "save_cell",
    "save_cell_text",
]


# --- reading --------------------------------------------------------------------------------------------------------


class _Table:
    """One TOML table being read: every value fetched by name, its path in the messages, unknown keys refused."""

    def __init__(self, value: Any, path: str) -> None:
        if not isinstance(value, dict):
            raise ValueError(f"{path or 'the file'}: a table, got {_shown(value)}")
        self.value, self.path = value, path
        self.used: set[str] = set()

    def at(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def has(self, key: str) -> bool:
        return key in self.value

    def raw(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.value:
            if default is ...:
                raise ValueError(f"{self.at(key)}: missing")
            return default
        return self.value[key]

    def table(self, key: str) -> _Table:
        return _Table(self.raw(key, {}), self.at(key))

    def number(self, key: str, default: Any = ..., *, low: float | None = None, positive: bool = False) -> float:
        return _number(self.raw(key, default), self.at(key), low=low, positive=positive)

    def integer(self, key: str, default: Any = ..., *, low: int = 0, high: int = 2**31) -> int:
        value = self.raw(key, default)
        if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
            raise ValueError(f"{self.at(key)}: an integer in [{low}, {high}], got {_shown(value)}")
        return value

    def text(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str) or not value or (choices and value not in choices):
            wanted = f"one of {', '.join(map(repr, choices))}" if choices else "a non-empty string"
            raise ValueError(f"{self.at(key)}: {wanted}, got {_shown(value)}")
        return value

    def numbers(
        self, key: str, count: int, default: Any = ..., *, unit: str, positive: bool = False
    ) -> tuple[Any, ...]:
        value, path = self.raw(key, default), self.at(key)
        if not isinstance(value, list | tuple) or len(value) != count:
            raise ValueError(f"{path}: {count} numbers ({unit}), got {_shown(value)}")
        return tuple(_number(v, f"{path}[{i}]", positive=positive) for i, v in enumerate(value))

    def pose(self, key: str, default: Any = ...) -> Pose:
        if default is not ... and key not in self.value:
            self.used.add(key)
            return default  # type: ignore[no-any-return]
        table = self.table(key) if self.has(key) else _Table(self.raw(key), self.at(key))
        pose = Pose(table.numbers("xyz", 3, unit="mm"), table.numbers("rpy", 3, (0.0, 0.0, 0.0), unit="deg"))
        table.done()
        return pose

    def done(self) -> None:
        unknown = sorted(set(self.value) - self.used)
        if unknown:
            known = ", ".join(sorted(self.used))
            raise ValueError(f"{self.path or 'the file'}: unknown key {', '.join(map(repr, unknown))} (known: {known})")


def _shown(value: Any) -> str:
    return "nothing" if value is ... else repr(value)


def _number(value: Any, path: str, *, low: float | None = None, positive: bool = False) -> float:
    if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{path}: a finite number, got {_shown(value)}")
    if positive and not value > 0:
        raise ValueError(f"{path}: must be > 0, got {value}")
    if low is not None and value < low:
        raise ValueError(f"{path}: must be ≥ {low}, got {value}")
    return float(value)


def _backend(table: _Table, key: str, check: Any) -> str:
    value = table.text(key, SIM)
    if value != SIM:
        try:
            check(value)
        except ValueError as exc:
            raise ValueError(f"{table.at(key)}: {SIM!r} or a real backend ({exc})") from None
    return value


def _roles(table: _Table, roles: tuple[str, ...]) -> None:
    missing = [r for r in roles if not table.has(r)]
    if missing:
        raise ValueError(f"{table.path}: missing {', '.join(map(repr, missing))} (a cell has {', '.join(roles)})")


def _arm(t: _Table) -> ArmSpec:
    m = t.table("motion")
    motion = Motion(*(m.number(f.name, getattr(Motion(), f.name), positive=True) for f in fields(Motion)))
    m.done()
    spec = ArmSpec(
        model=t.text("model", choices=ARM_ROLES),
        base=t.pose("base"),
        backend=_backend(t, "backend", arm_host),
        motion=motion,
        home_rad=t.numbers("home_rad", 6, DEFAULT_HOME_RAD, unit="rad"),
        hand_eye=t.pose("hand_eye", None),
    )
    t.done()
    limits = MODELS[spec.model].limits_rad
    bad = [i + 1 for i, q in enumerate(spec.home_rad) if not limits[i, 0] <= q <= limits[i, 1]]
    if bad:
        raise ValueError(
            f"{t.at('home_rad')}: joint(s) {bad} outside the {spec.model}'s limits "
            f"({math.degrees(limits[bad[0] - 1, 0]):.0f}° … {math.degrees(limits[bad[0] - 1, 1]):.0f}°)"
        )
    return spec


def _box(t: _Table) -> BoxSpec:
    spec = BoxSpec(
        t.pose("pose"), t.numbers("inner_mm", 3, unit="mm", positive=True), t.number("wall_mm", 8.0, positive=True)
    )
    t.done()
    return spec


def _outer_corners(box: BoxSpec) -> NDArray[np.float64]:
    """The 8 corners of a tote's outer walls and floor, world frame (mm)."""
    (length, width, height), wall = box.inner_mm, box.wall_mm
    half = np.array([length / 2 + wall, width / 2 + wall])
    local = np.array([[sx * half[0], sy * half[1], z] for sx in (-1, 1) for sy in (-1, 1) for z in (-wall, height)])
    T = box.pose.T
    corners: NDArray[np.float64] = local @ T[:3, :3].T + T[:3, 3]
    return corners


# the arms' base housings seen from above (mm): the UR5's is 149 mm across, the UR3's 128 mm
BASE_RADIUS_MM = {"ur5": 75.0, "ur3": 64.0}


def _solids(desc: CellDescription) -> list[tuple[str, shapely.Polygon, float, float]]:
    """What stands on the table: each tote (outer walls), the shelf and each arm's base, as (name, footprint seen
    from above, lowest z, highest z), world mm."""
    out = []
    for role, tote in desc.totes.items():
        c = _outer_corners(tote)
        out.append(
            (f"totes.{role}", shapely.MultiPoint(c[:, :2]).convex_hull, float(c[:, 2].min()), float(c[:, 2].max()))
        )
    sh = desc.shelf
    depth, width, height = sh.bin_inner_mm
    b = sh.board_mm
    half_w = (sh.columns * width + (sh.columns + 1) * b) / 2
    top = sh.floor_z_mm + sh.rows * (height + b)
    local = np.array([[x, y, z] for x in (0.0, -depth - b) for y in (-half_w, half_w) for z in (0.0, top)])
    T = sh.pose.T
    c = local @ T[:3, :3].T + T[:3, 3]
    out.append(("shelf", shapely.MultiPoint(c[:, :2]).convex_hull, float(c[:, 2].min()), float(c[:, 2].max())))
    for role, arm in desc.arms.items():
        x, y, z = arm.base.T[:3, 3]
        disc = shapely.Point(x, y).buffer(BASE_RADIUS_MM[arm.model])
        out.append((f"arms.{role}.base", disc, desc.table_top_z_mm, float(z)))
    return out


def _apart(desc: CellDescription) -> None:
    """Refuse a cell whose totes, shelf or arm bases stand in one another: their footprints seen from above share
    floor and their heights meet. Parts that only touch are allowed."""
    solids = _solids(desc)
    for k, (a, fa, a_low, a_high) in enumerate(solids):
        for b, fb, b_low, b_high in solids[k + 1 :]:
            if a_high <= b_low or b_high <= a_low:
                continue
            shared = fa.intersection(fb).area
            if shared <= 1.0:  # mm², above rounding
                continue
            if a.startswith("totes.") and b.startswith("totes."):
                raise ValueError(
                    f"totes: {a.removeprefix('totes.')} and {b.removeprefix('totes.')} overlap ({shared:,.0f} mm² of "
                    "floor under both, outer walls included); move one of their poses"
                )
            raise ValueError(f"{b}: stands in {a} ({shared:,.0f} mm² of floor under both); move one of their poses")


def _shelf(t: _Table) -> ShelfSpec:
    d = ShelfSpec(Pose())
    spec = ShelfSpec(
        pose=t.pose("pose"),
        rows=t.integer("rows", d.rows, low=1, high=MAX_ROWS),
        columns=t.integer("columns", d.columns, low=1, high=99),
        bin_inner_mm=t.numbers("bin_inner_mm", 3, d.bin_inner_mm, unit="mm", positive=True),
        board_mm=t.number("board_mm", d.board_mm, positive=True),
        floor_z_mm=t.number("floor_z_mm", d.floor_z_mm, low=0.0),
    )
    t.done()
    return spec


def _tools(t: _Table, arms: dict[str, ArmSpec]) -> ToolsSpec:
    g, s = t.table("gripper"), t.table("suction")
    d_g, d_s = GripperSpec(), SuctionSpec()
    gripper = GripperSpec(
        arm=g.text("arm", d_g.arm, choices=tuple(arms)),
        model=g.text("model", d_g.model, choices=tuple(GRIPPER_MODELS)),
        tcp=g.pose("tcp", d_g.tcp),
        port=g.integer("port", d_g.port, low=1, high=65535),
        open_counts=g.integer("open_counts", d_g.open_counts, high=255),
        closed_counts=g.integer("closed_counts", d_g.closed_counts, high=255),
    )
    if gripper.open_counts >= gripper.closed_counts:
        raise ValueError(f"{g.at('closed_counts')}: must be above open_counts ({gripper.open_counts})")
    g.done()
    digital = s.integer("digital_input", None, high=7) if s.has("digital_input") else None
    analog = s.integer("analog_input", high=1) if s.has("analog_input") else (0 if digital is None else None)
    if analog is not None and digital is not None:
        raise ValueError(f"{s.path}: analog_input or digital_input, not both (the vacuum sensor is one input)")
    suction = SuctionSpec(
        arm=s.text("arm", d_s.arm, choices=tuple(arms)),
        tcp=s.pose("tcp", d_s.tcp),
        cup_radius_mm=s.number("cup_radius_mm", d_s.cup_radius_mm, positive=True),
        output=s.integer("output", d_s.output, high=7),
        analog_input=analog,
        digital_input=digital,
        volts_atmosphere=s.number("volts_atmosphere", d_s.volts_atmosphere),
        volts_full_vacuum=s.number("volts_full_vacuum", d_s.volts_full_vacuum),
    )
    if analog is not None and suction.volts_atmosphere == suction.volts_full_vacuum:
        raise ValueError(f"{s.at('volts_full_vacuum')}: must differ from volts_atmosphere ({suction.volts_atmosphere})")
    s.done()
    t.done()
    return ToolsSpec(gripper, suction)


def _camera(c: _Table) -> CameraSpec:
    """A camera's table: its pose, intrinsics, backend and depth range."""
    i = c.table("intrinsics")
    fx, fy = (i.number(k, positive=True) for k in ("fx", "fy"))
    cx, cy = (i.number(k, low=0.0) for k in ("cx", "cy"))
    width, height = (i.integer(k, low=1, high=100_000) for k in ("width", "height"))
    intrinsics = Intrinsics(fx, fy, cx, cy, width, height)
    i.done()
    depth_range = c.numbers("depth_range_mm", 2, (200.0, 1500.0), unit="mm", positive=True)
    if depth_range[0] >= depth_range[1]:
        raise ValueError(f"{c.at('depth_range_mm')}: near below far, got {list(depth_range)}")
    camera = CameraSpec(c.pose("pose"), intrinsics, _backend(c, "backend", camera_spec), depth_range)
    c.done()
    return camera


def parse_cell(document: dict[str, Any]) -> CellDescription:
    """A cell description from a parsed TOML document; ValueError naming the field on anything wrong."""
    top = _Table(document, "")
    # a misspelt table is named first, not reported as the table it was meant to be going missing
    unknown = sorted(set(document) - set(TOP_KEYS))
    if unknown:
        raise ValueError(f"the file: unknown key {', '.join(map(repr, unknown))} (known: {', '.join(TOP_KEYS)})")
    version = top.integer("version", FORMAT_VERSION, low=0)
    if version != FORMAT_VERSION:
        raise ValueError(f"version: this program reads version {FORMAT_VERSION}, got {version}")
    arms_t, totes_t = top.table("arms"), top.table("totes")
    _roles(arms_t, ARM_ROLES)
    arms = {role: _arm(arms_t.table(role)) for role in ARM_ROLES}
    arms_t.done()
    _roles(totes_t, TOTE_ROLES)
    totes = {role: _box(totes_t.table(role)) for role in TOTE_ROLES}
    totes_t.done()
    camera = _camera(top.table("camera"))
    uncluttered = _camera(top.table("uncluttered_camera")) if top.has("uncluttered_camera") else None
    shelf = _shelf(top.table("shelf"))
    tools = _tools(top.table("tools"), arms)
    table_top = top.number("table_top_z_mm", CellDescription.table_top_z_mm)
    desc = CellDescription(top.text("name", "cell"), arms, camera, totes, shelf, tools, table_top, uncluttered)
    top.done()
    _apart(desc)
    return desc


def load_cell(path: str | Path) -> CellDescription:
    """Read a cell description file; ValueError (with the file's name) on bad TOML or a bad field."""
    return read_cell(path)[0]


PAPER_CELL_FILE = Path(__file__).with_name("cells") / "paper.toml"


def paper_cell_text() -> str:
    """The paper's cell as the bundled file writes it, with its comments on frames, units and where each part
    stands (the description is :func:`default_cell`; the file loads to the same)."""
    return PAPER_CELL_FILE.read_text(encoding="utf-8")


def read_cell(path: str | Path) -> tuple[CellDescription, str]:
    """A cell description file's description and its text as written (comments and all), read once."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    try:  # an editor's byte-order mark is no part of the TOML
        return parse_cell(tomllib.loads(text.removeprefix("\ufeff"))), text
    except (tomllib.TOMLDecodeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None
