"""The simulated cell as the placement state machine sees it (:class:`robot.placement_fsm.PlacementCell`), and the
evidence that judges each stage apart from what the machine believes.

What the machine may sense is what a real cell senses: the camera's view through a perceiver (ground truth or the
brand-name FCN), the gripper's "object detected", the suction's filtered "well attached". What the record says
comes from the physics (:class:`robot.sim_evidence.TrialEvidence`: whether each tool held the object from its lift
until its release), and the place is judged on the settled pose (:func:`robot.place_check.judge_place`, which also
plays the operator who confirms the place on a real cell).

The active method puts the object down "free of the clutter" in two ways, chosen by what perception saw before the
suction pick: a brand name that was visible facing up → the UR3 sets the object down in the uncluttered tote
(the paper's Fig. 3b), seen there by an overhead camera (the simulation's stand-in for the UR5's wrist camera, which
cannot look straight down on that tote from high enough in the paper's layout); a brand name that was not seen (Fig.
3c, the brand name underneath or on a side) → the UR3 lifts the object, turns the cup up so the underside faces the
fixed camera (then its sides, in turn) and holds it there, and the UR5 takes it from the cup (the paper: "Active
manipulation is able to handle BN-invisible cases that require cooperative dual-arm").

Units: millimetres, seconds (simulated); ``T_world_*`` in the cell's world frame (the cluttered tote's floor centre).
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from capture.hardware import ArmError
from robot.brand_pose import BrandPose, BrandPoseError, brand_pose
from robot.cell_spec import CellDescription
from robot.free_spot import set_down_spots
from robot.grasps import ProductGeometry, ShelfBin, TwoFingerGrasp, plan_two_finger
from robot.hardware import GripperError, ToolError
from robot.perception import BrandDetection, ObjectDetection, Perceiver, Perception
from robot.pick import CellPlanner
from robot.place_check import PlaceVerdict, judge_place
from robot.place_route import Route, RouteArm, plan_route, run_carry, run_insert, run_lift, run_pick, run_retreat
from robot.placement_fsm import Found, MotionFailed
from robot.present_moves import (
    Moves,
    NoPresentation,
    first_clear,
    put_down_candidates,
    set_down_after_turn_candidates,
    side_view_candidates,
    turn_up_candidates,
)
from robot.reach import Tote, check_suction, check_two_finger
from robot.sim_camera import CellCamera, looking_down
from robot.sim_cell import SimCell
from robot.sim_evidence import Keyframer, TrialEvidence
from robot.suction_points import SuctionPoses, suction_points, suction_poses

log = logging.getLogger(__name__)

RELEASE_ABOVE_FLOOR_MM = 25.0  # the shelf bin's release height: a tilt of a few degrees in the grip clears the lip
FRONT_INSET_MM = 15.0  # the brand face at least this far inside the opening
BACK_WALL_GAP_MM = 8.0  # and the product's back this far from the bin's back wall
RELEASE_GAP_MM = 40.0  # the gripper opens this much wider than the object (a bin wall beside it stays clear)
PUT_DOWN_GAP_MM = 10.0  # the object's underside above the uncluttered tote's floor when the vacuum goes off
GRIP_FORCE = 0.5  # of the gripper's force range
LIFT_MM = 150.0
# how far from vertical a face the cup takes may lean in the clutter (the cup approaches along the face's normal):
# the paper's rule wants "the surface normal … vertical to the tote", and most boxes in a pile of five or seven lie
# 20–40° from level, with no face nearer to it (one box in a pile of seven: 42 of its 26,143 pixels with a normal
# within 20°, 8,510 within 40°); whether the tilted pick holds is the physics' to judge; 20° is the cell's default
# for a single pick
CLUTTER_MAX_TILT_DEG = 40.0
SET_DOWN_MAX_TILT_DEG = 45.0  # a brand face within this of up stays on top when the object is set down
PRESS_MM = 3.0


@dataclass(frozen=True, eq=False)
class BrandSeen:
    detection: BrandDetection
    pose: BrandPose


@dataclass(frozen=True, eq=False)
class ObjectSeen:
    detection: ObjectDetection
    depth_mm: NDArray[np.uint16]


@dataclass(frozen=True, eq=False)
class GraspPlan:
    grasp: TwoFingerGrasp
    route: Route


class SimPlacementCell:
    """One trial's object ``instance`` (a product of ``catalog``) in ``cell``, seen by ``camera`` through
    ``perceiver``, to be placed in bin ``bin_name`` of ``description``'s shelf. ``keyframer`` (None: no pictures)
    renders the moments "perceive", "grasp", "lift", "place". With a perceiver that cannot tell instances apart (the
    FCN) the trial's object becomes the instance of the same product the gripper or cup actually holds."""

    def __init__(
        self,
        cell: SimCell,
        camera: CellCamera,
        perceiver: Perceiver,
        catalog: Mapping[str, ProductGeometry],
        description: CellDescription,
        instance: int,
        bin_name: str,
        keyframer: Keyframer | None = None,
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
        depth, width, height = self.bin.inner_mm
        # set down against the bin's back wall: a tall, thin product that tips as it is let go leans on the wall
        # and still shows its brand name, where one set down at the front falls flat
        n = catalog[self.slug].obj_to_brand()[:3, 2]
        extent = catalog[self.slug].support_mm(n) + catalog[self.slug].support_mm(-n)
        self.shelf_bin = ShelfBin(
            tuple(float(v) for v in self.bin.pose.T[:3, 3]),  # type: ignore[arg-type]
            tuple(float(v) for v in self.bin.opening),  # type: ignore[arg-type]
            (width, depth, height),
            front_inset_mm=max(FRONT_INSET_MM, depth - extent - BACK_WALL_GAP_MM),
            release_mm=RELEASE_ABOVE_FLOOR_MM,
        )
        self.planner = CellPlanner.of(cell)
        self.evidence = TrialEvidence(cell, instance, keyframer)
        self.where = "cluttered"  # where the object is to be picked from: cluttered, uncluttered, air (held up)
        self.brand_seen_in_clutter = False
        self.brand_up_in_clutter = False  # and facing up enough to stay on top when set down
        self.verdict: PlaceVerdict | None = None
        self.fixed_T_world_cam = camera.T_world_cam.copy()
        self._width_mm = 0.0
        self._suction_height_mm = 0.0
        self._leave_hand_over: Moves | None = None
        self._suction_point: NDArray[np.float64] | None = None  # the planned suction point (world, mm)
        self._failed_points: list[NDArray[np.float64]] = []  # where the cup did not attach in this trial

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

    def _posed_brand(self, perception: Perception, depth: NDArray[np.uint16]) -> tuple[BrandSeen | None, list[str]]:
        """The trial object's best-scored brand name whose pose the depth gives, and why the others gave none."""
        reasons: list[str] = []
        for detection in self._brands(perception):
            try:
                pose = brand_pose(detection, depth, self.camera.intrinsics, self.camera.T_world_cam)
                return BrandSeen(detection, pose), reasons
            except BrandPoseError as e:
                reasons.append(str(e))
        return None, reasons

    def _brand_faces_up(self, perception: Perception, depth: NDArray[np.uint16]) -> bool:
        """Whether the trial object's brand name is seen with its face's normal within ``SET_DOWN_MAX_TILT_DEG`` of
        world up: set down in a clear tote, a box settles on the face nearest its underside, and within 45° of up
        the brand face is the top-most, so it is the one the overhead camera then sees; a brand name seen on a side
        (a box leaning in the pile, seen by the oblique camera) would end on a side, seen edge-on from above."""
        seen, _ = self._posed_brand(perception, depth)
        return seen is not None and float(seen.pose.normal_world[2]) >= math.cos(math.radians(SET_DOWN_MAX_TILT_DEG))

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
        self.brand_seen_in_clutter = bool(self._brands(perception))
        self.brand_up_in_clutter = self._brand_faces_up(perception, depth)
        objects = [o for o in perception.objects if o.instance == self.instance]
        if not objects and any(o.instance is None for o in perception.objects):
            # an object FCN segments objects, not products: the trial points at its object, and the mask that
            # covers the object's centre in the image is the one to pick
            u, v = self._pixel_of(self.instance)
            objects = [o for o in perception.objects if o.instance is None and _covers(o.mask, u, v)]
        if not objects:
            return Found(None, f"no object of {self.slug} seen")
        best = max(objects, key=lambda o: int(o.mask.sum()))
        return Found(ObjectSeen(best, depth), f"{self.slug} seen ({int(best.mask.sum())} px)")

    def _pixel_of(self, instance: int) -> tuple[int, int]:
        """The pixel (column, row) where the camera sees the centre of ``instance`` now."""
        centre = self.cell.object_poses()[instance][:, 3]
        x, y, z = (np.linalg.inv(self.camera.T_world_cam) @ centre)[:3]
        i = self.camera.intrinsics
        return int(i.fx * x / z + i.cx), int(i.fy * y / z + i.cy)

    # --- the two-finger chain ---------------------------------------------------------------------------------
    def _tote(self) -> Tote:
        tote = self.planner.tote
        if self.where == "uncluttered":
            spec = self.cell.layout.uncluttered_tote
            return Tote(spec.T_world_tote, (float(spec.inner_mm[0]), float(spec.inner_mm[1]), float(spec.inner_mm[2])))
        return tote

    def plan_grasp(self, seen: object) -> Found:
        assert isinstance(seen, BrandSeen)
        product = self.catalog[self.slug]
        mount, tool = self.planner.gripper_mount, self.planner.gripper
        reasons: list[str] = []
        # the fingers must close level at the bin, or the lower one ends under the product and drags it out as
        # it backs off: along the reading direction with the text upright, or across the text's height with the
        # product stood on its side (too wide for the stroke the other way); a vertical pinch is the last resort
        for axis, roll in (("x", 0.0), ("y", 90.0), (None, 0.0)):
            shelf_bin = replace(self.shelf_bin, roll_deg=roll)
            plan = plan_two_finger(seen.pose, product, tool, shelf_bin, finger_axis=axis)
            if plan.grasp is None:
                reasons.append(plan.reason or "no grasp")
                continue
            for grasp in (plan.grasp, plan.grasp.flipped()):
                check = check_two_finger(grasp, tool, self._tote(), mount, self.cell.ur5.actual_joints(), False)
                if not check.ok and check.failure == "collision":
                    reasons.append(check.reason or "collision")
                    break
                assert grasp.place is not None
                route = plan_route(
                    self.cell.ur5,
                    self.cell.layout.T_flange_gripper,
                    grasp.T_world_pregrasp_tcp,
                    grasp.T_world_tcp,
                    grasp.T_world_lift_tcp,
                    grasp.place.T_world_tcp,
                    self.cell.layout.ur5_home_joints,
                )
                if isinstance(route, str):
                    reasons.append(route)
                    continue
                return Found(GraspPlan(grasp, route), f"grasp across {grasp.width_mm:.0f} mm, bin {self.bin_name}")
        return Found(None, "; ".join(dict.fromkeys(reasons)) or "no grasp")

    def grasp(self, plan: object) -> None:
        assert isinstance(plan, GraspPlan)
        arm = RouteArm(self.cell.ur5, self.cell.layout.T_flange_gripper)
        self._width_mm = plan.grasp.width_mm
        try:
            self.cell.gripper.activate()
            self.cell.gripper.open()
            run_pick(arm, plan.route)
            try:
                self.cell.gripper.close(force=GRIP_FORCE)
            except GripperError as e:
                # fingers still creeping at the timeout (an object turning between them) are not a failed
                # motion: the gripper's object signal judges the grasp, as check_grasp does after any close
                log.debug("close: %s", e)
            self._adopt(self.cell.held_by("gripper"))
            self.evidence.keyframe("grasp")
            self.evidence.start("pick")
            if self.where == "air":
                if not self.cell.gripper.object_detected:
                    # the cup keeps its hold until the fingers feel the object: they open and back off the way
                    # they came, and the machine (no object detected) tries again with the object still held up
                    self.cell.gripper.open()
                    arm.line(plan.route.T_world_pregrasp_tcp)
                    return
                self._hand_over()
            run_lift(arm, plan.route)
        except (ArmError, ToolError) as e:
            raise MotionFailed(str(e)) from e
        self.evidence.keyframe("lift")

    def _hand_over(self) -> None:
        """The UR5 holds the object the UR3 presented: the cup lets go and the UR3 goes home (straight down off the
        object first: a cup swinging home from under it would drag it out of the fingers)."""
        cell = self.cell
        cell.suction.vacuum_off()
        self.evidence.stop("first_pick")
        cell.wait(0.2)
        assert self._leave_hand_over is not None
        self._leave_hand_over(RouteArm(cell.ur3, cell.layout.T_flange_cup))
        self.where = "gripper"

    def grasp_detected(self) -> bool:
        return bool(self.cell.gripper.object_detected)

    def release_grasp(self) -> None:
        try:
            self.cell.gripper.open()
            self.cell.ur5.move_joints(np.asarray(self.cell.layout.ur5_home_joints, np.float64))
        except (ArmError, ToolError) as e:
            raise MotionFailed(str(e)) from e

    def place(self, plan: object) -> None:
        assert isinstance(plan, GraspPlan)
        arm = RouteArm(self.cell.ur5, self.cell.layout.T_flange_gripper)
        try:
            run_carry(arm, plan.route)
            # the pick ends at the bin's front: "the gripper held it without a drop until the place"
            self.evidence.stop("pick")
            run_insert(arm, plan.route)
            try:
                self.cell.gripper.move_to_mm(self._width_mm + RELEASE_GAP_MM)
            except ToolError as e:
                # fingers that do not reach the release width have let go all the same: back out, the place
                # is judged from where the product lies
                log.debug("release: %s", e)
            self.cell.wait(0.2)  # let go before backing off: pads still touching would drag it out
            run_retreat(arm, plan.route, self.cell.layout.ur5_home_joints)
            self.cell.wait(0.5)
        except (ArmError, ToolError) as e:
            raise MotionFailed(str(e)) from e
        finally:
            self.evidence.stop("pick")
        self.evidence.keyframe("place")

    def place_confirmed(self) -> bool:
        """The simulation's operator: the settled pose judged by the place rule."""
        self.verdict = judge_place(
            self.cell.object_poses()[self.instance], self.catalog[self.slug], self.description, self.bin_name
        )
        return self.verdict.success

    # --- the suction chain ------------------------------------------------------------------------------------
    def plan_suction(self, seen: object) -> Found:
        assert isinstance(seen, ObjectSeen)
        points = suction_points(
            seen.depth_mm,
            self.camera.intrinsics,
            seen.detection.mask,
            self.camera.T_world_cam,
            replace(self.planner.suction_params, max_tilt_deg=CLUTTER_MAX_TILT_DEG),
        )
        if not points:
            return Found(None, "no flat, level point away from the edges")
        # a point where the cup did not attach is not tried again while others remain (the object may have moved
        # a little since: "near" is within a cup's diameter)
        spacing = 2 * self.cell.layout.cup_radius_mm
        fresh = [
            p for p in points if all(np.linalg.norm(p.T_world_point[:3, 3] - f) > spacing for f in self._failed_points)
        ]
        reasons = []
        for point in fresh or points:
            poses = suction_poses(point, lift_mm=LIFT_MM, press_mm=PRESS_MM)
            check = check_suction(
                poses,
                self.planner.suction,
                self.planner.tote,
                self.planner.suction_mount,
                self.cell.ur3.actual_joints(),
            )
            if check.ok:
                self._suction_point = point.T_world_point[:3, 3].copy()
                return Found(poses.turned(check.turned_deg), f"suction point at z = {point.T_world_point[2, 3]:.0f} mm")
            reasons.append(check.reason or "refused")
        return Found(None, "; ".join(dict.fromkeys(reasons[:3])))

    def suck(self, plan: object) -> None:
        assert isinstance(plan, SuctionPoses)
        cell = self.cell
        cell.suction.expect(self.slug)
        try:
            cell.ur3.move_pose(cell.flange_for("suction", plan.T_world_pre_tcp))
            cell.suction.vacuum_on()
            cell.ur3.move_linear(cell.flange_for("suction", plan.T_world_tcp))
            cell.wait(0.1)
            self._adopt(cell.held_by("suction"))
            self.evidence.keyframe("grasp")
            self.evidence.start("first_pick")
            cell.ur3.move_linear(cell.flange_for("suction", plan.T_world_lift_tcp))
            cell.wait(0.3)
        except (ArmError, ToolError) as e:
            raise MotionFailed(str(e)) from e
        # how far the cup sits above what the object stood on: the put-down lowers it that far above a floor
        self._suction_height_mm = float(plan.T_world_tcp[2, 3]) + PRESS_MM
        self.evidence.keyframe("lift")

    def suction_attached(self) -> bool:
        return bool(self.cell.suction.well_attached)

    def release_suction(self) -> None:
        cell = self.cell
        if self._suction_point is not None:
            self._failed_points.append(self._suction_point)
        cell.suction.vacuum_off()
        self.evidence.stop("first_pick")
        try:
            cell.ur3.move_joints(np.asarray(cell.layout.ur3_home_joints, np.float64))
        except ArmError as e:
            raise MotionFailed(str(e)) from e

    def present(self) -> str:
        """Put the object down free of the clutter where its brand name will be seen: set down in the uncluttered
        tote when the brand name was seen facing up in the clutter or is seen so now, lifted clear of it (a brand
        name on top that other objects hid), else turned cup-up (the brand name underneath) and its sides shown
        (a brand name on a side)."""
        try:
            if self.brand_up_in_clutter:
                return f"brand name seen facing up in the clutter: {self._put_down()} in the uncluttered tote"
            if self._brand_faces_up(*self._look()):
                return f"brand name seen facing up once lifted: {self._put_down()} in the uncluttered tote"
            seen = "brand name seen on a side" if self.brand_seen_in_clutter else "brand name unseen"
            return f"{seen}: {self._turn_up()}"
        except (ArmError, ToolError) as e:
            raise MotionFailed(str(e)) from e

    def _put_down(self, T_world_down: NDArray[np.float64] | None = None) -> str:
        """Fig. 3b: the object to the uncluttered tote (its centre, or the clearest spot when something lies
        there), set down, the vacuum off; the camera that sees that tote takes over. ``T_world_down``: the cup
        pointing down as at the lift, when the object is held turned now (it is turned back first)."""
        cell = self.cell
        spec = cell.layout.uncluttered_tote
        centre = spec.T_world_tote[:3, 3]
        above_tote = looking_down((float(centre[0]), float(centre[1]), float(centre[2])), 700.0)
        self.camera.T_world_cam = above_tote
        spots = set_down_spots(
            self.camera.capture().depth,
            self.camera.intrinsics,
            above_tote,
            spec.T_world_tote,
            (float(spec.inner_mm[0]), float(spec.inner_mm[1])),
            need_mm=self.catalog[self.slug].footprint_radius_mm(),
        )
        self.camera.T_world_cam = self.fixed_T_world_cam.copy()
        home = np.asarray(cell.layout.ur3_home_joints, np.float64)
        release = self._suction_height_mm + PUT_DOWN_GAP_MM
        candidates = (
            put_down_candidates(cell.T_world_tcp("suction"), spots, release, home)
            if T_world_down is None
            else set_down_after_turn_candidates(T_world_down, spots, release, home)
        )
        chosen = first_clear(cell.ur3, cell.layout.T_flange_cup, candidates)
        arm = RouteArm(cell.ur3, cell.layout.T_flange_cup)
        chosen.approach(arm)
        cell.suction.vacuum_off()
        self.evidence.stop("first_pick")
        cell.wait(0.3)
        chosen.leave(arm)
        cell.wait(0.2)
        self.where = "uncluttered"
        self.camera.T_world_cam = above_tote
        return chosen.what

    def _turn_up(self) -> str:
        """Fig. 3c: the cup turned to point up where the fixed camera sees the object's underside, held there for
        the UR5; where the brand name is not seen there either, the object's four sides are shown in turn (a brand
        name on a side), the first that shows it held for the UR5 (the way home is tried now and taken at the
        hand-over). Where no view shows it (the cup may cover it on the face it holds), or the cup cannot be turned
        up at all, the object is set down in the uncluttered tote and looked at there."""
        cell = self.cell
        home = np.asarray(cell.layout.ur3_home_joints, np.float64)
        arm = RouteArm(cell.ur3, cell.layout.T_flange_cup)
        T_down = cell.T_world_tcp("suction")
        self.camera.T_world_cam = self.fixed_T_world_cam.copy()
        self.where = "air"
        try:
            chosen = first_clear(cell.ur3, cell.layout.T_flange_cup, turn_up_candidates(T_down, home))
        except NoPresentation as e:
            return f"not turned up ({e}): {self._put_down()} in the uncluttered tote"
        chosen.approach(arm)
        cell.wait(0.3)
        self._leave_hand_over = chosen.leave
        held = f"held up cup-up for the UR5, {chosen.what}"
        if self._brands(self._look()[0]):
            return held
        for name, candidates in side_view_candidates(cell.T_world_tcp("suction"), T_down, home):
            try:
                view = first_clear(cell.ur3, cell.layout.T_flange_cup, candidates)
            except NoPresentation as e:
                log.debug("side view %s: %s", name, e)
                continue
            view.approach(arm)
            cell.wait(0.3)
            self._leave_hand_over = view.leave
            if self._brands(self._look()[0]):
                return f"{held}, then {view.what} (the brand name on a side)"
        try:
            put = self._put_down(T_down)
        except NoPresentation as e:
            log.debug("set down after the views: %s", e)
            return f"{held}; no side showed the brand name"
        return f"{held}; no side showed the brand name: {put} in the uncluttered tote"

    def tidy(self) -> None:
        """After a trial that failed half way, what an operator's recovery does before the next: an object the
        UR3 still holds up is let go over the cluttered tote, the gripper opens, both arms go home (by a joint move,
        or put there where the links cannot pass)."""
        cell = self.cell
        if cell.suction.vacuum:
            cell.suction.vacuum_off()
            self.evidence.stop("first_pick")
            cell.wait(0.5)
        if cell.held_by("gripper"):
            with contextlib.suppress(ToolError):
                cell.gripper.open()
        moved = False
        for arm, home in ((cell.ur3, cell.layout.ur3_home_joints), (cell.ur5, cell.layout.ur5_home_joints)):
            target = np.asarray(home, np.float64)
            if np.allclose(arm.actual_joints(), target):
                continue
            moved = True
            try:
                arm.move_joints(target)
            except ArmError as e:
                log.debug("tidy: %s: put home (%s)", arm.model.name, e)
                arm.teleport(target)
        if moved:
            cell.wait(0.3)


def _covers(mask: NDArray[np.bool_], u: int, v: int, radius_px: int = 10) -> bool:
    """Whether ``mask`` has a pixel within ``radius_px`` of column ``u``, row ``v``."""
    h, w = mask.shape
    window = mask[max(0, v - radius_px) : max(0, v + radius_px + 1), max(0, u - radius_px) : max(0, u + radius_px + 1)]
    return 0 <= u < w and 0 <= v < h and bool(window.any())
