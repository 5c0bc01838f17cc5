"""One placement trial's object in the simulated cell, and what the cell's camera sees of it: the state both tools'
chains share (where the object is, what was seen of its brand name in the clutter) and the perception steps of the
placement state machine (:class:`robot.placement_fsm.PlacementCell`'s ``find_brand`` / ``find_object``).

What the machine may sense is what a real cell senses: the camera's view through a perceiver (ground truth or the
brand-name FCN). Units: millimetres, seconds (simulated); ``T_world_*`` in the cell's world frame.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robot.brand_pose import BrandPose, BrandPoseError, brand_pose
from robot.cell_spec import CellDescription
from robot.chain_cell import ChainCamera, ChainCell, Evidence
from robot.grasps import ProductGeometry
from robot.perception import BrandDetection, ObjectDetection, Perceiver, Perception
from robot.pick import CellPlanner
from robot.place_check import PlaceVerdict
from robot.placement_fsm import Found
from robot.present_moves import Moves
from robot.reach import Tote
from robot.shelf_bins import BinContents, ShelfBin
from robot.sim_cell import SimCell
from robot.sim_evidence import Keyframer, TrialEvidence

log = logging.getLogger(__name__)

RELEASE_ABOVE_FLOOR_MM = 25.0  # the shelf bin's release height: a tilt of a few degrees in the grip clears the lip
FRONT_INSET_MM = 15.0  # the brand face at least this far inside the opening
BACK_WALL_GAP_MM = 8.0  # and the product's back this far from the bin's back wall
SET_DOWN_MAX_TILT_DEG = 45.0  # a brand face within this of up stays on top when the object is set down
# where copies cannot be told apart: a brand name this far outside a tote's inner walls (on a box leaning on the rim)
# may still be on an object in it, and one with over this share of its pixels on the object's mask is the object's
TOTE_MARGIN_MM = 20.0
ON_MASK_SHARE = 0.5


@dataclass(frozen=True, eq=False)
class BrandSeen:
    detection: BrandDetection
    pose: BrandPose


@dataclass(frozen=True, eq=False)
class ObjectSeen:
    detection: ObjectDetection
    depth_mm: NDArray[np.uint16]


class TrialObject:
    """One trial's object ``instance`` (a product of ``catalog``) in ``cell``, seen by ``camera`` through
    ``perceiver``, to be placed in bin ``bin_name`` of ``description``'s shelf. ``keyframer`` (None: no pictures)
    renders the moments "perceive", "grasp", "lift", "place". With a perceiver that cannot tell instances apart (the
    FCN) the trial's object becomes the instance of the same product the gripper or cup actually holds. ``evidence``:
    what judges the trial (default: the simulation's physics, :class:`robot.sim_evidence.TrialEvidence`; a real
    cell's tool signals, :class:`robot.real_cell.SignalEvidence`). ``bins``: what the run has put in the shelf's bins
    so far (None: they are empty); the object is placed clear of it, and added to it once released."""

    def __init__(
        self,
        cell: ChainCell,
        camera: ChainCamera,
        perceiver: Perceiver,
        catalog: Mapping[str, ProductGeometry],
        description: CellDescription,
        instance: int,
        bin_name: str,
        keyframer: Keyframer | None = None,
        evidence: Evidence | None = None,
        bins: BinContents | None = None,
    ) -> None:
        if instance not in cell.products:
            raise ValueError(f"instance: no object {instance} in the cell (objects: {sorted(cell.products)})")
        self.cell = cell
        self.camera = camera
        self.perceiver = perceiver
        self.catalog = catalog
        self.description = description
        self.instance = instance
        self.slug = cell.products[instance].slug
        if self.slug not in catalog:
            raise ValueError(f"catalog: no geometry for {self.slug!r}")
        self.bin_name = bin_name
        self.bin = description.shelf.bin(bin_name)
        self.bins = BinContents() if bins is None else bins
        depth, width, height = self.bin.inner_mm
        # set down against the bin's back wall: a tall, thin product that tips as it is let go leans on the wall
        # and still shows its brand name, where one set down at the front falls flat
        self.shelf_bin = ShelfBin(
            tuple(float(v) for v in self.bin.pose.T[:3, 3]),  # type: ignore[arg-type]
            tuple(float(v) for v in self.bin.opening),  # type: ignore[arg-type]
            (width, depth, height),
            front_inset_mm=FRONT_INSET_MM,
            release_mm=RELEASE_ABOVE_FLOOR_MM,
            back_gap_mm=BACK_WALL_GAP_MM,
            taken=self.bins.taken(bin_name),
        )
        self.planner = CellPlanner.of(cell)
        if evidence is None:
            if not isinstance(cell, SimCell):
                raise ValueError("evidence: a cell other than the simulation's judges its trials by its own evidence")
            evidence = TrialEvidence(cell, instance, keyframer)
        self.evidence = evidence
        self.where = "cluttered"  # where the object is to be picked from: cluttered, uncluttered, air (held up)
        self._picked_from = "cluttered"  # the tote of the last suction pick: where an object the cup lost is sought
        self.brand_seen_in_clutter = False
        # and where it was seen facing up enough to stay on top when set down (None: it was not)
        self.brand_up_in_clutter: BrandSeen | None = None
        self._T_tcp_brand: NDArray[np.float64] | None = None  # the held object's brand name, in the cup's frame
        self.verdict: PlaceVerdict | None = None
        self.fixed_T_world_cam = camera.T_world_cam.copy()
        self._width_mm = 0.0
        self._suction_height_mm = 0.0
        self._leave_hand_over: Moves | None = None
        self._T_down: NDArray[np.float64] | None = None  # the cup pointing down as at the lift, before a turn-up
        self._suction_point: NDArray[np.float64] | None = None  # the planned suction point (world, mm)
        # the line along which the cup holds a curved surface, in the cup's frame (None: a flat face)
        self._hold_axis_tcp: NDArray[np.float64] | None = None
        self._long_axis_tcp: NDArray[np.float64] | None = None  # the held face's long side, in the cup's frame
        self._failed_points: list[NDArray[np.float64]] = []  # where the cup did not attach in this trial
        self._presented_held = True  # the cup held the object through the last presentation (its vacuum signal)

    def _adopt(self, held: frozenset[int]) -> None:
        """Where perception cannot tell copies apart, the trial follows the copy the tool took."""
        if self.instance in held:
            return
        same = [i for i in held if self.cell.products[i].slug == self.slug]
        if len(same) == 1:
            log.debug("trial object %d → %d (the same product)", self.instance, same[0])
            self.instance = self.evidence.instance = same[0]

    # --- perception -------------------------------------------------------------------------------------------
    def _look(self) -> tuple[Perception, NDArray[np.uint16]]:
        rgbd = self.camera.capture()
        return self.perceiver.perceive(rgbd.colour, rgbd.depth, self.camera.intrinsics), rgbd.depth

    def _brands(self, perception: Perception) -> list[BrandDetection]:
        mine = [
            b
            for b in perception.brands
            if (b.instance == self.instance if b.instance is not None else b.product_slug == self.slug)
        ]
        return sorted(mine, key=lambda b: -b.score)

    def _posed_brand(
        self,
        perception: Perception,
        depth: NDArray[np.uint16],
        on: NDArray[np.bool_] | None = None,
        held_up: bool = False,
    ) -> tuple[BrandSeen | None, list[str]]:
        """The trial object's best-scored brand name whose pose the depth gives, and why the others gave none.

        A perceiver that cannot tell copies apart (the FCN: no instance) names every copy's brand name with the same
        product: then only a brand name where the object is counts — inside the tote the object lies in (the other
        copy may lie in the other tote, both in the camera's view) and, with ``on`` (the object's mask in this
        image), mostly on that mask; ``held_up``: the cup holds the object up (lifted clear of the clutter), so its
        brand name is near the cup."""
        reasons: list[str] = []
        for detection in self._brands(perception):
            if detection.instance is None and on is not None and not _mostly_on(detection.mask, on):
                reasons.append(f"a brand name of {self.slug} off the object's mask (another copy)")
                continue
            try:
                pose = brand_pose(detection, depth, self.camera.intrinsics, self.camera.T_world_cam)
            except BrandPoseError as e:
                reasons.append(str(e))
                continue
            outside = None if detection.instance is not None else self._outside_its_tote(pose, held_up)
            if outside is not None:
                reasons.append(outside)
                continue
            return BrandSeen(detection, pose), reasons
        return None, reasons

    def _tote_now(self) -> Tote | None:
        """The tote the object lies in now (None: in neither: held up by the cup, or in the fingers)."""
        if self.where == "uncluttered":
            return self._uncluttered_tote()
        return self.planner.tote if self.where == "cluttered" else None

    def _uncluttered_tote(self) -> Tote:
        spec = self.cell.layout.uncluttered_tote
        return Tote(spec.T_world_tote, (float(spec.inner_mm[0]), float(spec.inner_mm[1]), float(spec.inner_mm[2])))

    def _outside_its_tote(self, pose: BrandPose, held_up: bool = False) -> str | None:
        """Why a brand name at ``pose`` cannot be the object's (it lies outside the object's tote, or, held up by
        the cup — ``held_up`` or where it is "air" — farther from the cup than the object's size reaches), or None."""
        at = ", ".join(f"{v:.0f}" for v in pose.T_world_brand[:3, 3])
        if held_up or self.where == "air":
            reach = _diagonal_mm(self.catalog[self.slug]) + TOTE_MARGIN_MM
            if np.linalg.norm(pose.T_world_brand[:3, 3] - self.cell.T_world_tcp("suction")[:3, 3]) <= reach:
                return None
            return f"a brand name of {self.slug} at ({at}) mm, farther than {reach:.0f} mm from the cup (another copy)"
        tote = self._tote_now()
        if tote is None:
            return None
        x, y = (np.linalg.inv(tote.T_world_tote) @ pose.T_world_brand[:, 3])[:2]
        half_x, half_y = tote.inner_size_mm[0] / 2 + TOTE_MARGIN_MM, tote.inner_size_mm[1] / 2 + TOTE_MARGIN_MM
        if abs(x) <= half_x and abs(y) <= half_y:
            return None
        return f"a brand name of {self.slug} at ({at}) mm, outside the {self.where} tote (another copy)"

    def _brand_in_view(self) -> bool:
        """Whether the camera sees the trial object's brand name now (a copy-blind detection only with a pose where
        its object is: see :meth:`_posed_brand`)."""
        perception, depth = self._look()
        mine = self._brands(perception)
        return any(b.instance is not None for b in mine) or (
            bool(mine) and self._posed_brand(perception, depth)[0] is not None
        )

    def _brand_up(
        self,
        perception: Perception,
        depth: NDArray[np.uint16],
        on: NDArray[np.bool_] | None = None,
        held_up: bool = False,
    ) -> BrandSeen | None:
        """The trial object's brand name where it is seen with its face's normal within ``SET_DOWN_MAX_TILT_DEG`` of
        world up (else None): set down in a clear tote, a box settles on the face nearest its underside, and within
        45° of up the brand face is the top-most, so it is the one the overhead camera then sees; a brand name seen
        on a side (a box leaning in the pile, seen by the oblique camera) would end on a side, seen edge-on from
        above."""
        seen, _ = self._posed_brand(perception, depth, on, held_up)
        up = seen is not None and float(seen.pose.normal_world[2]) >= math.cos(math.radians(SET_DOWN_MAX_TILT_DEG))
        return seen if up else None

    def now_s(self) -> float:
        return self.cell.time_s

    def find_brand(self) -> Found:
        self.evidence.keyframe("perceive")
        seen, reasons = self._posed_brand(*self._look())
        if seen is not None:
            return Found(seen, f"brand name of {self.slug} seen (score {seen.detection.score:.2f})")
        if reasons:
            return Found(None, f"brand name of {self.slug} seen, no pose: {reasons[0]}")
        return Found(None, f"no brand name of {self.slug} seen")

    def find_object(self) -> Found:
        self.evidence.keyframe("perceive")
        perception, depth = self._look()
        objects = [o for o in perception.objects if o.instance == self.instance]
        if not objects and any(o.instance is None for o in perception.objects):
            # an object FCN segments objects, not products: the trial points at its object, and the mask that
            # covers the object's centre in the image is the one to pick
            u, v = self._object_pixel(perception)
            objects = [o for o in perception.objects if o.instance is None and _covers(o.mask, u, v)]
        best = max(objects, key=lambda o: int(o.mask.sum())) if objects else None
        on = None if best is None or best.instance is not None else best.mask
        self.brand_seen_in_clutter = any(on is None or _mostly_on(b.mask, on) for b in self._brands(perception))
        self.brand_up_in_clutter = self._brand_up(perception, depth, on)
        if best is None:
            return Found(None, f"no object of {self.slug} seen")
        return Found(ObjectSeen(best, depth), f"{self.slug} seen ({int(best.mask.sum())} px)")

    def _object_pixel(self, perception: Perception) -> tuple[int, int]:
        """Where in ``perception``'s image the trial's object is: the simulation knows (its centre, projected)."""
        return self._pixel_of(self.instance)

    def _pixel_of(self, instance: int) -> tuple[int, int]:
        """The pixel (column, row) where the camera sees the centre of ``instance`` now."""
        centre = self.cell.object_poses()[instance][:, 3]
        x, y, z = (np.linalg.inv(self.camera.T_world_cam) @ centre)[:3]
        i = self.camera.intrinsics
        return int(i.fx * x / z + i.cx), int(i.fy * y / z + i.cy)


def _diagonal_mm(geometry: ProductGeometry) -> float:
    """The product's largest extent (mm): its box diagonal, or its cylinder's."""
    size = geometry.size_mm
    if geometry.shape == "cylinder":
        return math.hypot(2 * size["radius"], size["height"])
    return math.sqrt(size["width"] ** 2 + size["depth"] ** 2 + size["height"] ** 2)


def _mostly_on(brand: NDArray[np.bool_], mask: NDArray[np.bool_]) -> bool:
    """Whether most of a brand name's mask (over ``ON_MASK_SHARE`` of its pixels) lies on an object's mask."""
    pixels = int(np.count_nonzero(brand))
    return pixels > 0 and int(np.count_nonzero(brand & mask)) > ON_MASK_SHARE * pixels


def _covers(mask: NDArray[np.bool_], u: int, v: int, radius_px: int = 10) -> bool:
    """Whether ``mask`` has a pixel within ``radius_px`` of column ``u``, row ``v``."""
    h, w = mask.shape
    window = mask[max(0, v - radius_px) : max(0, v + radius_px + 1), max(0, u - radius_px) : max(0, u + radius_px + 1)]
    return 0 <= u < w and 0 <= v < h and bool(window.any())
