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
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from capture.hardware import ArmError
from robot.brand_pose import BrandPose
from robot.cell_boxes import CellBox
from robot.grasps import TwoFingerGrasp, translation
from robot.hardware import GripperError, ToolError
from robot.link_clearance import arm_boxes, box_spheres
from robot.place_check import judge_place
from robot.place_route import Route, RouteArm, plan_route, run_carry, run_insert, run_lift, run_pick, run_retreat
from robot.placement_fsm import Found, MotionFailed
from robot.present_moves import HAND_OVER_DROP_MM
from robot.reach import Tote, check_two_finger
from robot.shelf_bins import plan_grasp_into_bin
from robot.sim_suction_chain import SuctionChain
from robot.sim_trial_object import BrandSeen

log = logging.getLogger(__name__)

RELEASE_GAP_MM = 40.0  # the gripper opens this much wider than the object (a bin wall beside it stays clear)
GRIP_FORCE = 0.5  # of the gripper's force range
SUCTION_TOOL_RADIUS_MM = 11.0  # the UR3's shaft (8 mm) and the cup's square pad (10.6 mm half-width): its box


@dataclass(frozen=True, eq=False)
class GraspPlan:
    grasp: TwoFingerGrasp
    route: Route


class SimPlacementCell(SuctionChain):
    """The whole :class:`robot.placement_fsm.PlacementCell` of one trial in the simulated cell: the perception and
    the object's state (:class:`robot.sim_trial_object.TrialObject`, whose arguments it takes), the suction chain
    and presentation (:class:`robot.sim_suction_chain.SuctionChain`) and the UR5's two-finger chain here."""

    def plan_grasp(self, seen: object) -> Found:
        assert isinstance(seen, BrandSeen)
        return self._grasp_for(seen.pose, self._tote())

    def second_pick_possible(self, T_world_brand: NDArray[np.float64]) -> bool:
        pose = BrandPose(self.slug, T_world_brand, 0.0, 1.0, 0)
        return self._grasp_for(pose, self._uncluttered_tote()).item is not None

    def _grasp_for(self, pose: BrandPose, tote: Tote) -> Found:
        """The UR5's grasp and route for the brand name at ``pose`` in ``tote``, or why there is none."""
        product = self.catalog[self.slug]
        mount, tool = self.planner.gripper_mount, self.planner.gripper
        reasons: list[str] = []
        ur3 = self._ur3_boxes()  # it stands still while the UR5 plans: once for every candidate
        # the fingers must close level at the bin, or the lower one ends under the product and drags it out as
        # it backs off: along the reading direction with the text upright, or across the text's height with the
        # product stood on its side (too wide for the stroke the other way); a vertical pinch is the last resort
        for axis, roll in (("x", 0.0), ("y", 90.0), (None, 0.0)):
            shelf_bin = replace(self.shelf_bin, roll_deg=roll)
            plan = plan_grasp_into_bin(pose, product, tool, shelf_bin, finger_axis=axis)
            if plan.grasp is None:
                reasons.append(plan.reason or "no grasp")
                continue
            for grasp in (plan.grasp, plan.grasp.flipped()):
                check = check_two_finger(grasp, tool, tote, mount, self.cell.ur5.actual_joints(), False)
                if not check.ok and check.failure == "collision":
                    reasons.append(check.reason or "collision")
                    break
                assert grasp.place is not None
                # the product where the fingers will hold it, in the flange frame: kept clear along the carry
                T_flange_obj = self.cell.layout.T_flange_gripper @ np.linalg.inv(grasp.T_world_tcp) @ grasp.T_world_obj
                route = plan_route(
                    self.cell.ur5,
                    self.cell.layout.T_flange_gripper,
                    grasp.T_world_pregrasp_tcp,
                    grasp.T_world_tcp,
                    grasp.T_world_lift_tcp,
                    grasp.place.T_world_tcp,
                    self.cell.layout.ur5_home_joints,
                    held_spheres=box_spheres(product.half_box_mm(), T_flange_obj),
                    obstacles=ur3,
                )
                if isinstance(route, str):
                    reasons.append(route)
                    continue
                return Found(GraspPlan(grasp, route), f"grasp across {grasp.width_mm:.0f} mm, bin {self.bin_name}")
        return Found(None, "; ".join(dict.fromkeys(reasons)) or "no grasp")

    def _ur3_boxes(self) -> list[CellBox]:
        """The UR3's cup and shaft where it stands (at home, or under a hand-over) as a box: the UR5's carry keeps
        the product clear of it (a carry's arc over the cluttered tote swept a product into the cup of the UR3
        waiting at home, which knocked it out of the fingers). Not its links: the arms' links are drawn, not
        collided, in the simulation, and their boxes refused baseline carries whose wrists passed the UR3's (12 of the
        first 580 trials on ground truth at fe40bf7) — on a real cell, park the UR3 clear of the UR5's carries."""
        lay = self.cell.layout
        tool = (lay.suction_tcp_mm, SUCTION_TOOL_RADIUS_MM)
        joints = self.cell.ur3.actual_joints()
        return arm_boxes("UR3", self.cell.ur3.model, lay.T_world_ur3_base, joints, tool, links=False)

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
        """The UR5 holds the object the UR3 presented: the cup lets go. The UR3 stays where it is until the UR5 has
        placed the object (:meth:`_ur3_home`): its way home turns the wrist half round, and the cup on it sweeps up
        through where the object was, knocking it out of the fingers or the fingers off their grip."""
        cell = self.cell
        cell.suction.vacuum_off()
        self.evidence.stop("first_pick")
        cell.wait(0.2)
        # the cup straight down off the object first (the first move of its way home): the object lifted off a cup
        # still pressed into it drags on the lip and turns in the fingers
        RouteArm(cell.ur3, cell.layout.T_flange_cup).line(
            cell.T_world_tcp("suction") @ translation((0.0, 0.0, -HAND_OVER_DROP_MM))
        )
        self.where = "gripper"

    def _ur3_home(self) -> None:
        """The UR3 home from the hand-over (straight down off where the object was, then home), once nothing it
        could sweep through is above the cup; nothing when it is not waiting there."""
        if self._leave_hand_over is not None and self.where != "air":
            leave, self._leave_hand_over = self._leave_hand_over, None
            leave(RouteArm(self.cell.ur3, self.cell.layout.T_flange_cup))

    def grasp_detected(self) -> bool:
        return bool(self.cell.gripper.object_detected)

    def release_grasp(self) -> None:
        try:
            self.cell.gripper.open()
            self.cell.ur5.move_joints(np.asarray(self.cell.layout.ur5_home_joints, np.float64))
            self._ur3_home()  # a hand-over the fingers lost: the object is wherever it fell, not on the cup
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
                self.cell.gripper.move_to_mm(min(self._width_mm + RELEASE_GAP_MM, self.cell.layout.gripper.stroke_mm))
            except ToolError as e:
                # fingers that do not reach the release width have let go all the same: back out, the place
                # is judged from where the product lies
                log.debug("release: %s", e)
            self.cell.wait(0.2)  # let go before backing off: pads still touching would drag it out
            assert plan.grasp.place is not None
            self.bins.add(self.bin_name, plan.grasp.place.footprint)
            run_retreat(arm, plan.route, self.cell.layout.ur5_home_joints)
            # only now, the object let go in its bin: the UR3 going home while the fingers held the object at the
            # bin's front left it hanging there seconds longer, turning in the fingers
            self._ur3_home()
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
        with contextlib.suppress(ArmError):
            self._ur3_home()  # still under a hand-over: its own way home first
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
