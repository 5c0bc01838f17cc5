"""The two-finger grasp from a brand name's pose (its place in a shelf bin: :mod:`robot.shelf_bins`).

The paper (Sec. V-1): "we assume that the transforms from the brandname poses to grasp poses are known for each
object and its brandname", so ``T_world_grasp = T_world_brand @ T_brand_grasp``, with the product's own
``T_brand_grasp`` where the catalog has one and ``synth.products.grasp_offset`` (behind the brand name, half the
object deep) otherwise.

Frames (mm, ``T_a_b`` = frame b in frame a):

* brand (see :mod:`robot.brand_pose`): x the reading direction, z the outward normal, y = z × x (text up);
* object: synth's product frame (a box centred, width along x, depth along y, height along z, its front face at
  -y; a cylinder centred, its axis along z); ``T_obj_brand`` follows from the product's brand region;
* grasp: ``T_world_brand @ T_brand_grasp``: z points back toward the gripper (the gripper moves along -z), the
  fingers close along its x or y axis (:attr:`TwoFingerGrasp.finger_axis`);
* TCP: the gripper's tool centre point midway between the finger pads, z along the approach (out of the flange),
  the fingers closing along y. ``T_flange_tcp`` is the TCP offset of the arm's flange.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from robot.brand_pose import BrandPose, check_pose
from robot.robotiq import ROBOTIQ_2F_140
from synth.poses import brand_axes, brand_centre
from synth.products import grasp_offset

if TYPE_CHECKING:
    from robot.shelf_bins import PlacePlan

WORLD_UP = np.array([0.0, 0.0, 1.0])
PRE_GRASP_MM = 100.0
LIFT_MM = 150.0
BOX_SIZES = ("width", "depth", "height")
CYLINDER_SIZES = ("radius", "height")
# without a brand region: the brand centred on a box's front face, or on a cylinder's wrap at azimuth 0
DEFAULT_REGIONS = {
    "box": {"face": "front", "u0": 0.5, "v0": 0.5, "u1": 0.5, "v1": 0.5},
    "cylinder": {"face": "wrap", "u0": 0.0, "v0": 0.5, "u1": 0.0, "v1": 0.5},
}


def translation(v: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
    T = np.eye(4)
    T[:3, 3] = v
    return T


def unit_vector(v: NDArray[np.float64], field_name: str) -> NDArray[np.float64]:
    v = np.asarray(v, np.float64).reshape(3)
    n = float(np.linalg.norm(v))
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"{field_name}: expected a non-zero finite 3-vector, got {v.tolist()}")
    return v / n


@dataclass(frozen=True, eq=False)
class ProductGeometry:
    """What grasp planning needs of a product: its ``shape`` (``box`` or ``cylinder``), ``size_mm`` (box: width,
    depth, height; cylinder: radius, height), its brand region (face and texture rectangle, as the catalog stores
    it; None: centred on the front face / the wrap) and its ``T_brand_grasp`` (4×4, mm; None: the default)."""

    slug: str
    shape: str
    size_mm: Mapping[str, float]
    brand_region: Mapping[str, Any] | None = None
    T_brand_grasp: Sequence[Sequence[float]] | NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if self.shape not in ("box", "cylinder"):
            raise ValueError(f"shape: 'box' or 'cylinder', got {self.shape!r}")
        for key in BOX_SIZES if self.shape == "box" else CYLINDER_SIZES:
            value = self.size_mm.get(key)
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"size_mm.{key}: a positive length (mm) for a {self.shape}, got {value!r}")
        if self.T_brand_grasp is not None:
            check_pose(np.asarray(self.T_brand_grasp, np.float64), "T_brand_grasp")

    @property
    def region(self) -> Mapping[str, Any]:
        return self.brand_region if self.brand_region is not None else DEFAULT_REGIONS[self.shape]

    def brand_to_grasp(self) -> NDArray[np.float64]:
        """``T_brand_grasp``: the product's own, else ``grasp_offset(shape, size_mm)``."""
        raw = self.T_brand_grasp if self.T_brand_grasp is not None else grasp_offset(self.shape, self.size_mm)
        return np.array(raw, np.float64)

    def obj_to_brand(self) -> NDArray[np.float64]:
        """``T_obj_brand``: the brand frame at the brand region's centre on the surface, object frame (mm)."""
        n, u, v = brand_axes(self.shape, self.region)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2] = u, -v, n
        T[:3, 3] = brand_centre(self.shape, self.size_mm, self.region)
        return T

    def support_mm(self, direction_obj: NDArray[np.float64]) -> float:
        """How far the product reaches from its centre along a unit direction of the object frame (mm)."""
        d = np.asarray(direction_obj, np.float64)
        if self.shape == "box":
            half = np.array([self.size_mm[k] for k in BOX_SIZES]) / 2
            return float(np.abs(d) @ half)
        along = abs(float(d[2]))
        return self.size_mm["height"] / 2 * along + self.size_mm["radius"] * math.sqrt(max(0.0, 1.0 - along**2))

    def half_box_mm(self) -> tuple[float, float, float]:
        """Half the sizes of the box round the product along the object frame's x, y, z (mm): a box's own; a
        cylinder's radius, radius, half height."""
        if self.shape == "box":
            return (self.size_mm["width"] / 2, self.size_mm["depth"] / 2, self.size_mm["height"] / 2)
        r = self.size_mm["radius"]
        return (r, r, self.size_mm["height"] / 2)

    def footprint_radius_mm(self) -> float:
        """How far the product reaches from its centre along its longest dimension (mm): the room it needs on a
        floor, whichever way it lies."""
        if self.shape == "box":
            return max(self.size_mm[k] for k in BOX_SIZES) / 2
        return max(self.size_mm["radius"], self.size_mm["height"] / 2)


@dataclass(frozen=True)
class BoxPart:
    """A box of the tool: ``size_mm`` (x, y, z) centred at ``T_tcp_part`` (mm)."""

    name: str
    T_tcp_part: NDArray[np.float64]
    size_mm: tuple[float, float, float]

    def points_tcp(self) -> NDArray[np.float64]:
        """Its 8 corners in the TCP frame (mm)."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], np.float64)
        local = signs * np.asarray(self.size_mm) / 2
        return np.asarray(local @ self.T_tcp_part[:3, :3].T + self.T_tcp_part[:3, 3], np.float64)


@dataclass(frozen=True)
class CylinderPart:
    """A cylinder of the tool, axis along the part's z, centred at ``T_tcp_part`` (mm)."""

    name: str
    T_tcp_part: NDArray[np.float64]
    radius_mm: float
    length_mm: float
    sides: int = 16

    def points_tcp(self) -> NDArray[np.float64]:
        """The corners of a circumscribed ``sides``-gon prism (it holds the cylinder), TCP frame (mm)."""
        a = np.linspace(0.0, 2 * math.pi, self.sides, endpoint=False)
        r = self.radius_mm / math.cos(math.pi / self.sides)
        ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
        local = np.concatenate([np.c_[ring, np.full(self.sides, z)] for z in (-self.length_mm / 2, self.length_mm / 2)])
        return np.asarray(local @ self.T_tcp_part[:3, :3].T + self.T_tcp_part[:3, 3], np.float64)


ToolPart = BoxPart | CylinderPart


def _default_two_finger_tcp() -> NDArray[np.float64]:
    return translation((0.0, 0.0, 150.0))


@dataclass(frozen=True)
class TwoFingerTool:
    """A Robotiq 2F gripper (mm; the defaults: the cell's 2F-140, :data:`robot.robotiq.ROBOTIQ_2F_140`; for a 2F-85
    pass its ``stroke_mm`` and pad width): ``stroke_mm`` between the pads fully open; ``margin_mm`` added to the
    object's width for the opening (half on each side); the pads ``pad_length_mm`` long along the TCP's z, centred
    on the TCP; each finger ``finger_thickness_mm`` outside its pad along y, ``finger_width_mm`` along x, and
    ``finger_length_mm`` from the fingertip back to the body; the body a box ``body_size_mm`` (x, y, z) behind the
    fingers. ``T_flange_tcp``: the TCP offset."""

    stroke_mm: float = ROBOTIQ_2F_140.stroke_mm
    margin_mm: float = 10.0
    pad_length_mm: float = ROBOTIQ_2F_140.pad_mm[2]
    finger_thickness_mm: float = 10.0
    finger_width_mm: float = ROBOTIQ_2F_140.pad_mm[0]
    finger_length_mm: float = 70.0
    body_size_mm: tuple[float, float, float] = (70.0, 150.0, 80.0)
    T_flange_tcp: NDArray[np.float64] = field(default_factory=_default_two_finger_tcp)

    def __post_init__(self) -> None:
        check_pose(self.T_flange_tcp, "T_flange_tcp")
        if not self.stroke_mm > 0:
            raise ValueError(f"stroke_mm: must be positive, got {self.stroke_mm}")
        if self.finger_length_mm < self.pad_length_mm:
            raise ValueError("finger_length_mm: must be at least pad_length_mm")

    @property
    def reach_behind_tcp_mm(self) -> float:
        """How far an object may stand back toward the flange from the TCP before it meets the body (mm)."""
        return self.finger_length_mm - self.pad_length_mm / 2

    def parts(self, opening_mm: float) -> tuple[ToolPart, ...]:
        """The fingers at ``opening_mm`` between the pads and the body, TCP frame."""
        tip = self.pad_length_mm / 2
        finger_z = tip - self.finger_length_mm / 2
        offset = opening_mm / 2 + self.finger_thickness_mm / 2
        size = (self.finger_width_mm, self.finger_thickness_mm, self.finger_length_mm)
        body_z = tip - self.finger_length_mm - self.body_size_mm[2] / 2
        return (
            BoxPart("finger +y", translation((0.0, offset, finger_z)), size),
            BoxPart("finger -y", translation((0.0, -offset, finger_z)), size),
            BoxPart("gripper body", translation((0.0, 0.0, body_z)), self.body_size_mm),
        )


@dataclass(frozen=True, eq=False)
class TwoFingerGrasp:
    """A planned two-finger grasp (mm, world frame; TCP poses as in the module's frames): the brand pose it comes
    from, the grasp frame, the object pose it implies, the TCP at the grasp, ``pre_mm`` back along the approach
    and ``lift_mm`` straight up; the approach (unit, world), the grasp frame's axis the fingers close along, the
    object's width across the fingers, the opening to command, and the place in a bin where one was given."""

    product_slug: str
    T_world_brand: NDArray[np.float64]
    T_world_grasp: NDArray[np.float64]
    T_world_obj: NDArray[np.float64]
    T_world_tcp: NDArray[np.float64]
    T_world_pregrasp_tcp: NDArray[np.float64]
    T_world_lift_tcp: NDArray[np.float64]
    approach_world: NDArray[np.float64]
    finger_axis: str
    width_mm: float
    opening_mm: float
    place: PlacePlan | None = None

    def flipped(self) -> TwoFingerGrasp:
        """The same grasp with the gripper turned 180° about its approach (the fingers are symmetric): the object
        ends where it would have; the wrist turns the other way."""
        turn = np.diag([-1.0, -1.0, 1.0, 1.0])
        place = self.place
        if place is not None:
            place = replace(place, T_world_tcp=place.T_world_tcp @ turn, T_world_pre_tcp=place.T_world_pre_tcp @ turn)
        return replace(
            self,
            T_world_tcp=self.T_world_tcp @ turn,
            T_world_pregrasp_tcp=self.T_world_pregrasp_tcp @ turn,
            T_world_lift_tcp=self.T_world_lift_tcp @ turn,
            place=place,
        )


@dataclass(frozen=True, eq=False)
class GraspPlan:
    """A grasp, or None and why not."""

    grasp: TwoFingerGrasp | None
    reason: str | None = None

    @property
    def ok(self) -> bool:
        return self.grasp is not None


_AXIS_NAMES = {"x": "along the reading direction", "y": "across the text's height"}


def _tcp_in_grasp(axis: str) -> NDArray[np.float64]:
    """``R_grasp_tcp``: TCP z = -grasp z (the gripper moves along -z), TCP y = the grasp's finger axis."""
    y = np.eye(3)[:, 0 if axis == "x" else 1]
    z = np.array([0.0, 0.0, -1.0])
    R = np.eye(4)
    R[:3, 0], R[:3, 1], R[:3, 2] = np.cross(y, z), y, z
    return R


def plan_two_finger(
    brand: BrandPose,
    product: ProductGeometry,
    tool: TwoFingerTool | None = None,
    finger_axis: str | None = None,
    pre_mm: float = PRE_GRASP_MM,
    lift_mm: float = LIFT_MM,
) -> GraspPlan:
    """The two-finger grasp of ``product`` from its brand pose (with the place in a bin:
    :func:`robot.shelf_bins.plan_grasp_into_bin`).

    The fingers close along the grasp frame's ``finger_axis`` (``"x"`` or ``"y"``; None: the one across which the
    product is narrower). The TCP is the grasp frame's origin moved along that axis to the middle of the product
    there, because the coupled fingers centre what they close on. The opening is the product's full extent across
    the fingers plus ``tool.margin_mm``; a grasp needing more than the stroke, or one where the product stands back
    toward the flange farther than the fingers reach, is refused with the reason.
    """
    tool = tool or TwoFingerTool()
    if brand.product_slug != product.slug:
        raise ValueError(f"product: {product.slug!r} is not the brand's product {brand.product_slug!r}")
    if finger_axis not in (None, "x", "y"):
        raise ValueError(f"finger_axis: 'x', 'y' or None, got {finger_axis!r}")
    if pre_mm < 0 or lift_mm < 0:
        raise ValueError(f"pre_mm, lift_mm: must not be negative, got {pre_mm}, {lift_mm}")
    T_brand_grasp = product.brand_to_grasp()
    T_obj_grasp = product.obj_to_brand() @ T_brand_grasp
    T_world_obj = brand.T_world_brand @ np.linalg.inv(product.obj_to_brand())

    def extent(axis: str) -> tuple[float, float]:
        """(full width, offset of the middle from the grasp origin) of the product along a grasp axis (mm)."""
        d = T_obj_grasp[:3, 0 if axis == "x" else 1]
        hi, lo = product.support_mm(d), product.support_mm(-d)
        centre = float(T_obj_grasp[:3, 3] @ d)
        return hi + lo, (hi - lo) / 2 - centre

    widths = {axis: extent(axis) for axis in ("x", "y")}
    axis = finger_axis or min(widths, key=lambda a: widths[a][0])
    width, shift = widths[axis]
    opening = width + tool.margin_mm
    if opening > tool.stroke_mm:
        others = (
            ""
            if finger_axis
            else f" (and {widths['x' if axis == 'y' else 'y'][0] + tool.margin_mm:.0f} mm the other way)"
        )
        return GraspPlan(
            None,
            f"too wide: {product.slug} needs a {opening:.0f} mm opening {_AXIS_NAMES[axis]} ({width:.0f} mm + "
            f"{tool.margin_mm:.0f} mm margin){others}, over the {tool.stroke_mm:.0f} mm stroke",
        )
    T_grasp_tcp = translation(np.eye(3)[0 if axis == "x" else 1] * shift) @ _tcp_in_grasp(axis)
    T_obj_tcp = T_obj_grasp @ T_grasp_tcp
    behind = product.support_mm(-T_obj_tcp[:3, 2]) + float(T_obj_tcp[:3, 3] @ T_obj_tcp[:3, 2])
    if behind > tool.reach_behind_tcp_mm:
        return GraspPlan(
            None,
            f"too deep: {product.slug} stands {behind:.0f} mm back from the grasp centre toward the flange; the "
            f"fingers reach {tool.reach_behind_tcp_mm:.0f} mm before the gripper body",
        )
    T_world_grasp = brand.T_world_brand @ T_brand_grasp
    T_world_tcp = T_world_grasp @ T_grasp_tcp
    approach = T_world_tcp[:3, 2].copy()
    return GraspPlan(
        TwoFingerGrasp(
            product.slug,
            brand.T_world_brand,
            T_world_grasp,
            T_world_obj,
            T_world_tcp,
            T_world_tcp @ translation((0.0, 0.0, -pre_mm)),
            translation(WORLD_UP * lift_mm) @ T_world_tcp,
            approach,
            axis,
            width,
            opening,
        )
    )
