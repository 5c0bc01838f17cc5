"""The UR5's whole pick-and-place motion, tried on a twin of the arm before the real one moves.

A place in a shelf bin turns the tool from pointing down into the tote to pointing into the bin, and the arm's
nearest-solution moves do not always find a way: a joint move to the bin can sweep the links under the table, and
the straight line into a bin can need a configuration flip half way. So the route is chosen, not hoped for: the
product is lifted straight up to ``carry_z_mm``, the arm takes one of the inverse-kinematics solutions of the pose
high in front of the bin (``carry``) by a joint move, goes straight down to ``back_mm`` in front of the release
(``pre-place``) and straight in (``place``); back out the same line, then home. Each candidate solution is tried in
full — every waypoint solved, every joint limit and the table clearance checked, exactly as
:class:`robot.arms.SimPathArm` will check it — and the first that passes all of it is the route.

Units: millimetres, radians; ``T_world_*`` in the cell's world frame, TCP poses of the arm's tool.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from capture.hardware import ArmError
from capture.kinematics import ik_solutions, joint_distance, nearest_turns
from robot.arms import CONTACT_SPEED_MM_S, SimPathArm, nearest_solution
from robot.cell_boxes import CellBox
from robot.grasps import translation

CARRY_Z_MM = (450.0, 350.0, 250.0)  # well above the totes' rims (the joint move happens in front of the shelf)
# the joint move to a pick ends this high above the pre-grasp, and a line goes down: a joint move's arc to a
# pre-grasp 100 mm over the uncluttered tote's floor swept the open fingers through the cluttered tote's 150 mm wall
# beside it, which splayed them past their stroke, and the grasp closed on nothing
HOVER_Z_MM = 300.0
BACK_MM = (250.0, 180.0)  # the product's far end stays in front of the shelf until the last line
FRONT_MM = 150.0


@dataclass(frozen=True, eq=False)
class Route:
    """The motion of one pick and place, TCP poses (world, mm) and the carry's joints (rad)."""

    T_world_pregrasp_tcp: NDArray[np.float64]
    T_world_grasp_tcp: NDArray[np.float64]
    T_world_lift_tcp: NDArray[np.float64]
    T_world_up_tcp: NDArray[np.float64]
    carry_joints: NDArray[np.float64]
    T_world_carry_tcp: NDArray[np.float64]
    T_world_pre_tcp: NDArray[np.float64]
    T_world_place_tcp: NDArray[np.float64]
    # straight above the pre-grasp at HOVER_Z_MM, where the joint move to the pick ends (None: at the pre-grasp)
    T_world_hover_tcp: NDArray[np.float64] | None = None


class RouteArm:
    """An arm and its tool's ``T_flange_tcp``: TCP poses in, moves out."""

    def __init__(self, arm: SimPathArm, T_flange_tcp: NDArray[np.float64]) -> None:
        self.arm = arm
        self._inv_tcp = np.linalg.inv(T_flange_tcp)
        self._inv_base = np.linalg.inv(arm.T_world_base)

    def flange(self, T_world_tcp: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray(self._inv_base @ T_world_tcp @ self._inv_tcp)

    def pose(self, T_world_tcp: NDArray[np.float64]) -> None:
        self.arm.move_pose(self.flange(T_world_tcp))

    def line(self, T_world_tcp: NDArray[np.float64]) -> None:
        self.arm.move_linear(self.flange(T_world_tcp))

    def joints(self, q: NDArray[np.float64]) -> None:
        self.arm.move_joints(q)

    def pose_like(self, T_world_tcp: NDArray[np.float64], reference: NDArray[np.float64]) -> None:
        """A joint move to the TCP pose ``T_world_tcp`` (world, mm) in the arm's configuration (shoulder, elbow and
        wrist branch) nearest the joints ``reference`` (rad; e.g. home's, elbow up), not the one nearest where it
        stands (:meth:`pose`); each joint then at the whole turn nearest where it stands, so that no joint spins a
        full turn on the way."""
        result = nearest_solution(self.flange(T_world_tcp), np.asarray(reference, np.float64), model=self.arm.model)
        if result.joints is None:
            raise ArmError(f"{self.arm.model.name} target pose: {result.reason}")
        near = nearest_turns(result.joints, np.asarray(self.arm.actual_joints(), np.float64), model=self.arm.model)
        self.arm.move_joints(result.joints if near is None else near)

    def until_contact(self, T_world_tcp: NDArray[np.float64], speed_mm_s: float = CONTACT_SPEED_MM_S) -> bool:
        """A slow straight line toward ``T_world_tcp`` (TCP, world, mm), stopped where the tool meets resistance;
        whether it did (:meth:`robot.arms.SimPathArm.move_until_contact`)."""
        return self.arm.move_until_contact(self.flange(T_world_tcp), speed_mm_s)

    def path(self, poses: Sequence[NDArray[np.float64]]) -> None:
        """Straight lines through ``poses`` (TCP, world, mm) in order, one planned motion."""
        self.arm.move_path([self.flange(T) for T in poses])


def up_to(T_world_tcp: NDArray[np.float64], z_mm: float) -> NDArray[np.float64]:
    """``T_world_tcp`` raised to world height ``z_mm`` (never lowered)."""
    T = T_world_tcp.copy()
    T[2, 3] = max(float(T[2, 3]), z_mm)
    return T


def _pick_moves(arm: RouteArm, route: Route) -> None:
    run_pick(arm, route)
    run_lift(arm, route)


def plan_route(
    arm: SimPathArm,
    T_flange_tcp: NDArray[np.float64],
    T_world_pregrasp_tcp: NDArray[np.float64],
    T_world_grasp_tcp: NDArray[np.float64],
    T_world_lift_tcp: NDArray[np.float64],
    T_world_place_tcp: NDArray[np.float64],
    home_joints: Sequence[float] | NDArray[np.float64],
    *,
    carry_z_mm: Sequence[float] = CARRY_Z_MM,
    back_mm: Sequence[float] = BACK_MM,
    front_mm: float = FRONT_MM,
    held_spheres: NDArray[np.float64] | None = None,
    obstacles: Sequence[CellBox] = (),
) -> Route | str:
    """The route from the arm's current joints through the grasp to the release in the bin and home again, or why
    there is none (the last candidate's failure). Carry heights and pre-place distances are tried in the order
    given: high and far back first, as a person would carry a product past the tote's rim and into a bin.

    ``held_spheres`` (K, 4: centres in the flange frame and radii, mm; :func:`robot.link_clearance.box_spheres`):
    the product in the fingers, kept clear of the cell's boxes along the carry (the joint move's arc can swing it
    through a shelf board the links pass); the straight line into the bin is the bin's to take (the place plan
    fitted the product inside it). ``obstacles``: what else the carry must keep clear of (the other arm where it
    waits, :func:`robot.link_clearance.arm_boxes`: a carry's arc swept a product through the UR3's cup)."""
    reason = "no route tried"
    carrying = arm.clearance.carrying(held_spheres) if held_spheres is not None and arm.clearance is not None else None
    if carrying is not None and obstacles:
        carrying = carrying.among(obstacles)
    # from above where the arm can come down so (a held-up hand-over or a far pick may not allow it)
    hovers = (up_to(T_world_pregrasp_tcp, HOVER_Z_MM), None)
    for z in carry_z_mm:
        T_up = up_to(T_world_lift_tcp, z)
        for hover in hovers:
            probe = RouteArm(arm.twin(), T_flange_tcp)
            start = Route(
                T_world_pregrasp_tcp, T_world_grasp_tcp, T_world_lift_tcp, T_up, np.zeros(6), T_up, T_up, T_up, hover
            )
            try:
                _pick_moves(probe, start)
                break
            except ArmError as e:
                reason = f"pick: {e}"
        else:
            continue
        at_up = probe.arm.actual_joints()
        for back in back_mm:
            T_pre = T_world_place_tcp @ translation((0.0, 0.0, -back))
            # the joint move ends well in front of the shelf: its arc never sweeps the product into the boards
            T_carry = up_to(T_pre @ translation((0.0, 0.0, -front_mm)), z)
            solutions = ik_solutions(probe.flange(T_carry), model=arm.model)
            candidates = [q for q in (nearest_turns(s, at_up, model=arm.model) for s in solutions) if q is not None]
            if not candidates:
                reason = f"carry: no pose {back:.0f} mm in front of the bin at z = {z:.0f} mm within reach and limits"
                continue
            for q in sorted(candidates, key=lambda q: joint_distance(q, at_up)):
                route = Route(
                    T_world_pregrasp_tcp,
                    T_world_grasp_tcp,
                    T_world_lift_tcp,
                    T_up,
                    q,
                    T_carry,
                    T_pre,
                    T_world_place_tcp,
                    hover,
                )
                twin = RouteArm(probe.arm.twin(), T_flange_tcp)
                try:
                    if carrying is not None:
                        twin.arm.clearance = carrying
                    run_carry(twin, route)
                    twin.arm.clearance = arm.clearance
                    run_insert(twin, route)
                    run_retreat(twin, route, home_joints)
                except ArmError as e:
                    reason = f"place: {e}"
                    continue
                return route
    return reason


def run_pick(arm: RouteArm, route: Route) -> None:
    """Above the pre-grasp by a joint move (straight to it without a hover), down to it and on to the grasp by lines
    (the caller closes the gripper between this and :func:`run_lift`)."""
    if route.T_world_hover_tcp is None:
        arm.pose(route.T_world_pregrasp_tcp)
    else:
        arm.pose(route.T_world_hover_tcp)
        arm.line(route.T_world_pregrasp_tcp)
    arm.line(route.T_world_grasp_tcp)


def run_lift(arm: RouteArm, route: Route) -> None:
    arm.line(route.T_world_lift_tcp)
    arm.line(route.T_world_up_tcp)


def run_carry(arm: RouteArm, route: Route) -> None:
    """Carry the product to the bin's front (pre-place): where the pick ends and the place begins."""
    arm.joints(route.carry_joints)
    arm.line(route.T_world_pre_tcp)


def run_insert(arm: RouteArm, route: Route) -> None:
    """Straight into the bin (the caller opens the gripper, then :func:`run_retreat`)."""
    arm.line(route.T_world_place_tcp)


def run_retreat(arm: RouteArm, route: Route, home_joints: Sequence[float] | NDArray[np.float64]) -> None:
    """Back out of the bin the way it came, to the carry pose in front of the shelf, and home from there (a joint
    move from right in front of the bin can swing the wrist into the shelf's boards)."""
    arm.line(route.T_world_pre_tcp)
    arm.line(route.T_world_carry_tcp)
    arm.joints(np.asarray(home_joints, np.float64))
