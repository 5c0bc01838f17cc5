"""The place in a shelf bin with the brand name facing out, and where in the bin: clear of what is already there.

The paper's place: "the robot should put it in the designated bin with the brandname facing outward" (Sec. VII).
Several objects share a bin (a Duplicated-2 scene's two copies, a Clutter-7 scene's seven objects in six bins), so
each is put where it and the fingers holding it stay clear of what the run put there before: pushed to the back wall
where the bin is empty (a tall, thin product that tips as it is let go leans on the wall), else beside or in front
of the earlier ones. Released at the spot an earlier object takes, the held object met it, turned in the fingers
and ended with its brand name sideways or inward, or on the floor (the active method's ground-truth run at 3a3ac0d:
23 of 96 places into a bin already holding an object failed, 12 of 430 into an empty one).

What is in a bin is the run's own record (:class:`BinContents`: where each object was released), as a real cell
knows it; it is never read from the simulation's physics.

Frames: ``T_world_*`` (mm) in the cell's world frame. On a bin's floor, the placing frame: ``across`` along the
placed brand's reading direction (left to right for someone looking into the bin), 0 on the bin's centre line;
``in`` from the opening's plane toward the back wall.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from robot.brand_pose import BrandPose
from robot.grasps import (
    PRE_GRASP_MM,
    WORLD_UP,
    GraspPlan,
    ProductGeometry,
    TwoFingerTool,
    plan_two_finger,
    translation,
    unit_vector,
)

SIDE_GAP_MM = 25.0  # across: the fingers open 20 mm a side at the release, and a little to spare
DEPTH_GAP_MM = 10.0  # in: between an object and the one behind it


@dataclass(frozen=True)
class Footprint:
    """A rectangle on a bin's floor in its placing frame (mm): ``left_mm`` … ``right_mm`` across, ``front_mm`` …
    ``back_mm`` in from the opening."""

    left_mm: float
    right_mm: float
    front_mm: float
    back_mm: float

    def meets(self, other: Footprint, across_gap_mm: float, in_gap_mm: float) -> bool:
        """Whether the two come within the gaps of each other both across and in."""
        return (
            self.left_mm < other.right_mm + across_gap_mm
            and other.left_mm < self.right_mm + across_gap_mm
            and self.front_mm < other.back_mm + in_gap_mm
            and other.front_mm < self.back_mm + in_gap_mm
        )


class BinContents:
    """What a run has put in each shelf bin (bin name → the footprints of the objects released there), in order.
    An object that then fell out still counts: its spot stays unused, which costs room, never a collision."""

    def __init__(self) -> None:
        self._placed: dict[str, list[Footprint]] = {}

    def taken(self, bin_name: str) -> tuple[Footprint, ...]:
        return tuple(self._placed.get(bin_name, ()))

    def add(self, bin_name: str, footprint: Footprint) -> None:
        self._placed.setdefault(bin_name, []).append(footprint)


@dataclass(frozen=True)
class ShelfBin:
    """A shelf bin (mm, world frame): the centre of its floor, the horizontal unit direction ``opening_world`` out of
    its open front, and its inner ``width`` (across the opening), ``depth`` (along it) and ``height``. The object
    is released with its lowest point (or the lower finger's) ``release_mm`` above the floor and its brand face at
    least ``front_inset_mm`` behind the opening; with ``back_gap_mm`` it goes as far back as that leaves to the back
    wall (else its brand face exactly ``front_inset_mm`` in). ``roll_deg`` turns it about the opening's axis (0: the
    text upright, 90: the text reading upward, a product too wide for the fingers stood on its side so they close
    level). ``taken``: what is in the bin already (:class:`BinContents`)."""

    floor_centre_world: tuple[float, float, float]
    opening_world: tuple[float, float, float]
    inner_size_mm: tuple[float, float, float]
    front_inset_mm: float = 15.0
    release_mm: float = 5.0
    roll_deg: float = 0.0
    back_gap_mm: float | None = None
    taken: tuple[Footprint, ...] = ()

    def __post_init__(self) -> None:
        o = unit_vector(np.asarray(self.opening_world, np.float64), "opening_world")
        if abs(float(o @ WORLD_UP)) > 1e-6:
            raise ValueError(f"opening_world: must be horizontal (no z component), got {list(self.opening_world)}")
        if len(self.inner_size_mm) != 3 or min(self.inner_size_mm) <= 0:
            raise ValueError(f"inner_size_mm: three positive lengths, got {self.inner_size_mm}")
        if self.back_gap_mm is not None and self.back_gap_mm < 0:
            raise ValueError(f"back_gap_mm: must not be negative, got {self.back_gap_mm}")


@dataclass(frozen=True, eq=False)
class PlacePlan:
    """Where the object goes in the bin: ``T_world_obj`` and ``T_world_brand`` once placed (the brand's normal along
    the opening, its reading direction horizontal, text up), the TCP at the release and ``PRE_GRASP_MM`` back, and
    the object's ``footprint`` on the bin's floor (for :class:`BinContents`)."""

    T_world_obj: NDArray[np.float64]
    T_world_brand: NDArray[np.float64]
    T_world_tcp: NDArray[np.float64]
    T_world_pre_tcp: NDArray[np.float64]
    footprint: Footprint


def placed_brand_rotation(opening_world: NDArray[np.float64], roll_deg: float = 0.0) -> NDArray[np.float64]:
    """``R_world_brand`` facing out of a bin: z along the opening, y (text up) world up, x = y × z horizontal
    (left to right for someone looking into the bin); ``roll_deg`` turns x and y about z (counter-clockwise seen
    from the front)."""
    z = unit_vector(opening_world, "opening_world")
    x = np.cross(WORLD_UP, z)
    c, s = math.cos(math.radians(roll_deg)), math.sin(math.radians(roll_deg))
    return np.stack([c * x + s * WORLD_UP, -s * x + c * WORLD_UP, z], axis=1)


def plan_grasp_into_bin(
    brand: BrandPose,
    product: ProductGeometry,
    tool: TwoFingerTool,
    shelf_bin: ShelfBin,
    finger_axis: str | None = None,
    pre_mm: float = PRE_GRASP_MM,
) -> GraspPlan:
    """:func:`robot.grasps.plan_two_finger` with the place in ``shelf_bin`` (:attr:`TwoFingerGrasp.place`), or why
    the product, placed brand out, does not fit the bin or finds no room there."""
    plan = plan_two_finger(brand, product, tool, finger_axis=finger_axis, pre_mm=pre_mm)
    if plan.grasp is None:
        return plan
    g = plan.grasp
    T_obj_tcp = np.linalg.inv(g.T_world_obj) @ g.T_world_tcp
    placed = place_in_bin(product, T_obj_tcp, g.width_mm, tool, shelf_bin, pre_mm)
    if isinstance(placed, str):
        return GraspPlan(None, placed)
    return GraspPlan(replace(g, place=placed))


def place_in_bin(
    product: ProductGeometry,
    T_obj_tcp: NDArray[np.float64],
    width_mm: float,
    tool: TwoFingerTool,
    shelf_bin: ShelfBin,
    pre_mm: float = PRE_GRASP_MM,
) -> PlacePlan | str:
    """The release pose in the bin, held as ``T_obj_tcp`` with the fingers ``width_mm`` apart, ``pre_mm`` back for
    the pre-place; or the reason the product does not fit the bin or finds no room in it."""
    o = unit_vector(np.asarray(shelf_bin.opening_world, np.float64), "opening_world")
    R_world_brand = placed_brand_rotation(o, shelf_bin.roll_deg)
    T_obj_brand = product.obj_to_brand()
    R_world_obj = R_world_brand @ T_obj_brand[:3, :3].T
    lateral = R_world_brand[:, 0]

    def reach(d_world: NDArray[np.float64]) -> float:
        return product.support_mm(R_world_obj.T @ d_world)

    # the closed fingers, with the object at the origin: the lowest of their corners may lie under the object
    T_obj0_tcp = np.eye(4)
    T_obj0_tcp[:3, :3] = R_world_obj
    T_obj0_tcp = T_obj0_tcp @ T_obj_tcp
    fingers = np.concatenate([p.points_tcp() for p in tool.parts(width_mm)[:2]])
    fingers = fingers @ T_obj0_tcp[:3, :3].T + T_obj0_tcp[:3, 3]
    low = min(-reach(-WORLD_UP), float(fingers[:, 2].min()))
    width, depth, height = shelf_bin.inner_size_mm
    front = float(R_world_obj @ T_obj_brand[:3, 3] @ o)  # the brand face's offset from the centre along o
    along = front + reach(-o)
    across = reach(lateral) + reach(-lateral)
    tall = reach(WORLD_UP) - low + shelf_bin.release_mm
    inset = shelf_bin.front_inset_mm
    if shelf_bin.back_gap_mm is not None:
        inset = max(inset, depth - along - shelf_bin.back_gap_mm)
    if along > depth - shelf_bin.front_inset_mm or across > width or tall > height:
        return (
            f"does not fit the bin: {product.slug} placed brand out takes {across:.0f} × {along:.0f} × {tall:.0f} mm "
            f"(across × deep × high) of the bin's {width:.0f} × {depth - shelf_bin.front_inset_mm:.0f} × "
            f"{height:.0f} mm"
        )
    # object and fingers in the placing frame, relative to the object's centre
    body = (-reach(-lateral), reach(lateral), -front, along - front)
    held = (
        min(body[0], float((fingers @ lateral).min())),
        max(body[1], float((fingers @ lateral).max())),
        min(body[2], float((fingers @ -o).min())),
        max(body[3], float((fingers @ -o).max())),
    )
    spot = _free_spot(shelf_bin, width, inset, front, body, held)
    if isinstance(spot, str):
        return f"no room in the bin: {product.slug} placed brand out {spot}"
    u, v = spot  # the object's centre: across, in
    floor = np.asarray(shelf_bin.floor_centre_world, np.float64)
    centre = floor + o * (depth / 2 - v) + lateral * u + WORLD_UP * (shelf_bin.release_mm - low)
    T_world_obj = np.eye(4)
    T_world_obj[:3, :3], T_world_obj[:3, 3] = R_world_obj, centre
    T_world_tcp = T_world_obj @ T_obj_tcp
    return PlacePlan(
        T_world_obj,
        T_world_obj @ T_obj_brand,
        T_world_tcp,
        T_world_tcp @ translation((0.0, 0.0, -pre_mm)),
        Footprint(u + body[0], u + body[1], v + body[2], v + body[3]),
    )


def _free_spot(
    shelf_bin: ShelfBin,
    width: float,
    inset: float,
    front: float,
    body: tuple[float, float, float, float],
    held: tuple[float, float, float, float],
) -> tuple[float, float] | str:
    """The object's centre (across, in; mm) in the bin's placing frame: its brand face ``inset`` in, else in front of
    what is there; centred, else against the left or the right wall. The object and the fingers (``body``,
    ``held``: left, right, front, back from the centre) keep :data:`SIDE_GAP_MM` across or :data:`DEPTH_GAP_MM` in
    from every taken footprint along their whole way in from the opening, and fingers pushed against a side wall
    keep :data:`SIDE_GAP_MM` from it."""
    centred = -(body[0] + body[1]) / 2
    walls = (-width / 2 + SIDE_GAP_MM - held[0], width / 2 - SIDE_GAP_MM - held[1])
    taken = shelf_bin.taken
    centres = sorted({inset + front, *(t.front_mm - DEPTH_GAP_MM - held[3] for t in taken)}, reverse=True)
    for v in centres:
        if v - front < shelf_bin.front_inset_mm - 1e-6:
            continue
        for k, u in enumerate((centred, *walls)):
            if k and held[1] - held[0] > width - SIDE_GAP_MM:
                continue  # against one wall it would reach the other
            way = Footprint(u + held[0], u + held[1], min(0.0, v + held[2]), v + held[3])
            if not any(way.meets(t, SIDE_GAP_MM, DEPTH_GAP_MM) for t in taken):
                return u, v
    return (
        f"takes {held[1] - held[0]:.0f} × {body[3] - body[2]:.0f} mm (across with the fingers × deep), and the "
        f"{len(taken)} object(s) in the {width:.0f} mm wide bin leave no such room"
    )


__all__: Sequence[str] = [
    "BinContents",
    "Footprint",
    "PlacePlan",
    "ShelfBin",
    "place_in_bin",
    "placed_brand_rotation",
    "plan_grasp_into_bin",
]
