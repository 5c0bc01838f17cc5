"""The active method's first half in the simulated cell: the UR3's suction pick out of the clutter and the
presentation that follows (:class:`robot.placement_fsm.PlacementCell`'s ``plan_suction`` … ``present``).

The object is put down "free of the clutter" in two ways, chosen by what perception saw: a brand name seen facing up
→ set down in the uncluttered tote (the paper's Fig. 3b); a brand name not seen, or seen on a side (Fig. 3c) → the
cup turned up where the fixed camera sees the underside, then the sides, and held there for the UR5.

Units: millimetres, seconds (simulated); ``T_world_*`` in the cell's world frame.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from capture.hardware import ArmError
from robot.footprint import long_axis
from robot.free_spot import set_down_spots
from robot.hardware import ToolError
from robot.place_route import RouteArm
from robot.placement_fsm import Found, MotionFailed
from robot.present_moves import (
    NoPresentation,
    first_clear,
    put_down_candidates,
    set_down_after_turn_candidates,
    set_down_tcp,
    side_view_candidates,
    turn_up_candidates,
    yaw_onto_deg,
)
from robot.reach import Tote, check_suction
from robot.sim_camera import looking_down
from robot.sim_trial_object import ObjectSeen, TrialObject
from robot.suction_points import SuctionPoses, suction_points, suction_poses, surface_axis

log = logging.getLogger(__name__)

LIFT_MM = 150.0
# how far from vertical a face the cup takes may lean in the clutter (the cup approaches along the face's normal):
# the paper's rule wants "the surface normal … vertical to the tote", and most boxes in a pile of five or seven lie
# 20–40° from level, with no face nearer to it (one box in a pile of seven: 42 of its 26,143 pixels with a normal
# within 20°, 8,510 within 40°); whether the tilted pick holds is the physics' to judge; 20° is the cell's default
# for a single pick
CLUTTER_MAX_TILT_DEG = 40.0
# and how curved the surface under the cup may be (surface variation over a cup-sized window): the simulated SR300's
# depth noise alone lifts it to about 0.006 on a flat face at the fixed camera's range, so the smallest cylinder
# (demo-orbit, 36 mm radius: 0.0026 noise-free) measured 0.011–0.012 at its 10th percentile where it lay alone, and
# no point passed the cell's 0.01 (16 of 28 "no flat, level point" in a ground-truth run); 0.015 keeps creases
# (over 0.03) out
CLUTTER_MAX_CURVATURE = 0.015
FIT_MARGIN_MM = 5.0  # a set-down's footprint at least this far inside the uncluttered tote's walls
PRESS_MM = 3.0
# how the cup comes to a point, in order (pre-suction distance in mm, from straight above rather than along the
# normal): the UR3 behind the tote's -y wall cannot reach 100 mm out along the normal of some faces near the far
# wall, and the normal's line of a face that leans toward a wall may cross it below the rim; from above, or from
# nearer, the same pick may still be made (a scale-0.3 ground-truth run: 10 of 213 active trials refused so)
SUCTION_APPROACHES: tuple[tuple[float, bool], ...] = ((100.0, False), (100.0, True), (50.0, False), (50.0, True))


class SuctionChain(TrialObject):
    """The suction pick and the presentation of one trial's object (see :class:`TrialObject` for its arguments)."""

    def _tote(self) -> Tote:
        """The tote the object is to be picked from now."""
        return self._uncluttered_tote() if self.where == "uncluttered" else self.planner.tote

    def set_down_unseen(self) -> bool:
        """The object lies in the uncluttered tote, where the cup set it down (the caller saw no brand name)."""
        return self.where == "uncluttered"

    def held_up(self) -> bool:
        """The cup holds the object up for the UR5 (turned cup-up, or a side shown)."""
        return self.where == "air"

    def set_down_held(self) -> str:
        """The object the cup holds up (the UR5 cannot take it there) set down in the uncluttered tote, turned back
        cup-down as at the lift first (Fig. 3b after 3c); how."""
        assert self._T_down is not None, "set_down_held: nothing is held up"
        self._presented_held = True
        try:
            how = self._put_down(self._T_down)
        except NoPresentation as e:
            raise MotionFailed(f"not set down: {e}") from e
        except (ArmError, ToolError) as e:
            raise MotionFailed(str(e)) from e
        self._leave_hand_over = None
        self._after_presenting()
        return f"set down instead: {how} in the uncluttered tote"

    def plan_suction(self, seen: object) -> Found:
        assert isinstance(seen, ObjectSeen)
        points = suction_points(
            seen.depth_mm,
            self.camera.intrinsics,
            seen.detection.mask,
            self.camera.T_world_cam,
            replace(
                self.planner.suction_params, max_tilt_deg=CLUTTER_MAX_TILT_DEG, max_curvature=CLUTTER_MAX_CURVATURE
            ),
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
        for point, (pre_mm, from_above) in itertools.product(fresh or points, SUCTION_APPROACHES):
            poses = suction_poses(point, pre_mm, LIFT_MM, PRESS_MM, from_above=from_above)
            check = check_suction(
                poses,
                self.planner.suction,
                self._tote(),
                self.planner.suction_mount,
                self.cell.ur3.actual_joints(),
            )
            if check.ok:
                self._suction_point = point.T_world_point[:3, 3].copy()
                chosen = poses.turned(check.turned_deg)
                axis = surface_axis(
                    seen.depth_mm, self.camera.intrinsics, seen.detection.mask, self.camera.T_world_cam, point
                )
                self._hold_axis_tcp = None if axis is None else chosen.T_world_tcp[:3, :3].T @ axis
                long = long_axis(
                    seen.depth_mm,
                    self.camera.intrinsics,
                    seen.detection.mask,
                    self.camera.T_world_cam,
                    point.T_world_point[:3, 3],
                    point.normal,
                )
                self._long_axis_tcp = None if long is None else chosen.T_world_tcp[:3, :3].T @ long
                curved = "" if axis is None else ", on a curved surface"
                return Found(chosen, f"suction point at z = {point.T_world_point[2, 3]:.0f} mm{curved}")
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
            # seen just before (this attempt's perception): the cup now holds it where it was seen, unless the brand
            # name lies farther from the cup than the product reaches (a perceiver that tells copies apart only by
            # product may have seen it on another copy)
            up = self.brand_up_in_clutter
            self._T_tcp_brand = None
            reach = self.catalog[self.slug].footprint_radius_mm() * 2
            if up is not None and np.linalg.norm(up.pose.T_world_brand[:3, 3] - plan.T_world_tcp[:3, 3]) <= reach:
                self._T_tcp_brand = np.linalg.inv(plan.T_world_tcp) @ up.pose.T_world_brand
            self.evidence.keyframe("grasp")
            # "First Pick" is the pick out of the clutter: one from the clear tote (the object set down there and
            # picked up again for another presentation) leaves it judged as it was
            self._picked_from = self.where
            if self.where != "uncluttered":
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
            if self.where == "air" and self._leave_hand_over is not None:
                self._leave_hand_over(RouteArm(cell.ur3, cell.layout.T_flange_cup))  # down off the turn, home
            else:
                cell.ur3.move_joints(np.asarray(cell.layout.ur3_home_joints, np.float64))
        except ArmError as e:
            raise MotionFailed(str(e)) from e
        # the next try looks where the object was picked from: it is still there, or fell back there most likely
        self.where = self._picked_from
        self.camera.T_world_cam = (
            self.uncluttered_view() if self.where == "uncluttered" else self.fixed_T_world_cam.copy()
        )
        self._leave_hand_over = None

    def presented(self) -> bool:
        return self._presented_held

    def present(self) -> str:
        """Put the object down free of the clutter where its brand name will be seen: set down in the uncluttered
        tote when the brand name was seen facing up in the clutter or is seen so now, lifted clear of it (a brand
        name on top that other objects hid), else turned cup-up (the brand name underneath) and its sides shown
        (a brand name on a side)."""
        self._presented_held = True
        try:
            how = self._present()
        except (ArmError, ToolError) as e:
            raise MotionFailed(str(e)) from e
        self._after_presenting()
        return how

    def _after_presenting(self) -> None:
        """Whether the cup held the object through the presentation just made, and where a lost one is sought."""
        if self.where == "air":  # held up for the UR5: the cup must still hold it now
            self._presented_held = self.suction_attached()
        if not self._presented_held:
            self._suction_point = None  # it held; the object fell later: no point to avoid next time
            if self.where == "uncluttered":  # lost on the way to the clear tote: it fell nearer where it came from
                self.where = self._picked_from

    def _present(self) -> str:
        if self.brand_up_in_clutter is not None:
            return f"brand name seen facing up in the clutter: {self._put_down()} in the uncluttered tote"
        lifted = self._brand_up(*self._look(), held_up=True)
        if lifted is not None:
            self._T_tcp_brand = np.linalg.inv(self.cell.T_world_tcp("suction")) @ lifted.pose.T_world_brand
            return f"brand name seen facing up once lifted: {self._put_down()} in the uncluttered tote"
        seen = "brand name seen on a side" if self.brand_seen_in_clutter else "brand name unseen"
        return f"{seen}: {self._turn_up()}"

    def _put_down(self, T_world_down: NDArray[np.float64] | None = None) -> str:
        """Fig. 3b: the object to the uncluttered tote (its centre, or the clearest spot when something lies
        there), set down, the vacuum off; the camera that sees that tote takes over. ``T_world_down``: the cup
        pointing down as at the lift, when the object is held turned now (it is turned back first)."""
        cell = self.cell
        spec = cell.layout.uncluttered_tote
        above_tote = self.uncluttered_view()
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
        touch = self._suction_height_mm  # the cup as high above the floor as above what the object stood on
        T_ref = cell.T_world_tcp("suction") if T_world_down is None else T_world_down
        turns = self.set_down_turns(T_ref, spots[0])

        def before_descent() -> None:
            # held above the tote: it reaches the floor (a seal that leaks as it touches down leaves the object in
            # this tote, where the UR5 looks next); lost before: it fell on the way, back into the clutter or beside
            self._presented_held = self.suction_attached()

        candidates = (
            put_down_candidates(T_ref, spots, touch, home, turns_deg=turns, before_descent=before_descent)
            if T_world_down is None
            else set_down_after_turn_candidates(
                T_ref, spots, touch, home, turns_deg=turns, before_descent=before_descent
            )
        )
        chosen = first_clear(cell.ur3, cell.layout.T_flange_cup, candidates)
        arm = RouteArm(cell.ur3, cell.layout.T_flange_cup)
        chosen.approach(arm)  # its descent asks the vacuum first (before_descent): lost on the way, or still held
        cell.suction.vacuum_off()
        self.evidence.stop("first_pick")
        cell.wait(0.3)
        chosen.leave(arm)
        cell.wait(0.2)
        self.where = "uncluttered"
        self.camera.T_world_cam = above_tote
        return chosen.what

    def uncluttered_view(self) -> NDArray[np.float64]:
        """The ``T_world_cam`` of the camera that sees the uncluttered tote: in the simulation one 700 mm straight
        above its centre (the stand-in for the UR5's wrist camera, which cannot look straight down on that tote
        from high enough in the paper's layout)."""
        centre = self.cell.layout.uncluttered_tote.T_world_tote[:3, 3]
        return looking_down((float(centre[0]), float(centre[1]), float(centre[2])), 700.0)

    def set_down_turns(self, T_world_lift_tcp: NDArray[np.float64], spot_mm: Sequence[float]) -> list[float]:
        """The headings (turns about the vertical from the one held at ``T_world_lift_tcp``, degrees) to set the
        object down at on ``spot_mm`` (world x, y, floor z), best first. With its long side known
        (:func:`robot.footprint.long_axis`): along the tote's long side (an object as long as the tote is wide
        meets its rim otherwise), across it, as held; without: as held. Where the brand name's pose on the cup is
        known (seen facing up), the headings at which the object's footprint fits inside the tote's walls
        (``FIT_MARGIN_MM``) come first, and of those the first at which the UR5 could then grasp it, judged by the
        UR5's own planning (:meth:`second_pick_possible`) on where the brand name will lie: its fingers need room in
        the tote beside the object as much as the object needs it."""
        spec = self.cell.layout.uncluttered_tote
        side = [float(v) for v in spec.T_world_tote[:2, 1 if spec.inner_mm[1] >= spec.inner_mm[0] else 0]]
        turns = [0.0]
        if self._long_axis_tcp is not None:
            along = yaw_onto_deg(set_down_tcp(T_world_lift_tcp, spot_mm, 0.0), self._long_axis_tcp, side)
            turns = list(dict.fromkeys([round(along), round((along + 180.0) % 180.0 - 90.0), 0.0]))
        if self._T_tcp_brand is None:
            return [float(t) for t in turns]
        product = self.catalog[self.slug]
        T_obj_brand = product.obj_to_brand()
        predicted = {}
        for turn in turns:  # where the brand name and the object will lie, set down at each heading
            T_world_brand = set_down_tcp(T_world_lift_tcp, spot_mm, turn) @ self._T_tcp_brand
            T_world_obj = T_world_brand @ np.linalg.inv(T_obj_brand)
            # on the floor: lowered until its lowest point touches it
            low = product.support_mm(T_world_obj[:3, :3].T @ np.array([0.0, 0.0, -1.0]))
            T_world_brand[2, 3] += float(spot_mm[2]) + low - T_world_obj[2, 3]
            predicted[turn] = (T_world_brand, T_world_obj)
        # a heading whose footprint would not fit inside the tote's walls goes last, however the UR5 likes it
        axes = spec.T_world_tote[:3, :2].T
        inner = np.asarray(spec.inner_mm[:2], np.float64)

        def fits(turn: float) -> bool:
            R = predicted[turn][1][:3, :3]
            extent = np.array([product.support_mm(R.T @ a) + product.support_mm(-R.T @ a) for a in axes])
            return bool(np.all(extent <= inner - 2 * FIT_MARGIN_MM))

        turns = [t for t in turns if fits(t)] + [t for t in turns if not fits(t)]
        for k, turn in enumerate(turns):  # the first heading the UR5 could grasp at goes first (one plan, mostly)
            if fits(turn) and self.second_pick_possible(predicted[turn][0]):
                return [float(t) for t in [turn, *turns[:k], *turns[k + 1 :]]]
        return [float(t) for t in turns]

    def second_pick_possible(self, T_world_brand: NDArray[np.float64]) -> bool:
        """Whether the UR5 could take the object from the uncluttered tote with its brand name at
        ``T_world_brand`` (mm): the two-finger chain's planner answers (:class:`robot.sim_placement.
        SimPlacementCell`); a suction chain alone has none and takes every heading as possible."""
        return True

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
        self._T_down = T_down.copy()
        self.camera.T_world_cam = self.fixed_T_world_cam.copy()
        self.where = "air"
        try:
            chosen = first_clear(
                cell.ur3, cell.layout.T_flange_cup, turn_up_candidates(T_down, home, hold_axis_tcp=self._hold_axis_tcp)
            )
        except NoPresentation as e:
            return f"not turned up ({e}): {self._put_down()} in the uncluttered tote"
        chosen.approach(arm)
        cell.wait(0.3)
        self._leave_hand_over = chosen.leave
        held = f"held up cup-up for the UR5, {chosen.what}"
        if not self.suction_attached():
            return f"{held}; the cup no longer holds it"
        if self._brand_in_view():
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
            if not self.suction_attached():
                return f"{held}, then {view.what}; the cup no longer holds it"
            if self._brand_in_view():
                return f"{held}, then {view.what} (the brand name on a side)"
        try:
            put = self._put_down(T_down)
        except NoPresentation as e:
            log.debug("set down after the views: %s", e)
            return f"{held}; no side showed the brand name"
        return f"{held}; no side showed the brand name: {put} in the uncluttered tote"
