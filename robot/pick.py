"""One pick attempt in the simulated cell, perception to physics: a view, what perception finds in it, the grasp
planned from it and checked (reach, tote rim), the motion, and the outcome read off the physics state.

The two picks of the brand-name paper (Sec. III-C): the UR5's two-finger grasp from the brand name ("we predict
the grasp locations of the two-finger gripper based on the predicted brandname bounding rectangles in the
affordance map") and the UR3's suction pick ("we search and filter the area in the affordance map where the surface
normal is vertical to the tote and the curvature is lower than the threshold as the final picking point").

Perception is a :class:`robot.perception.Perceiver`: the ground truth of the rendered view (the switch that
measures grasping apart from perception) or the brand-name FCN the composition root wires in. The outcome never
comes from the planner's belief: a pick succeeded when the physics says the tool holds a product that rose
``LIFTED_FRACTION`` of the lift and still holds it after ``HOLD_S``.

Units: millimetres, seconds; poses ``T_world_*`` in the cell's world frame (the cluttered tote's floor centre).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from capture.hardware import ArmError
from capture.kinematics import UR3, nearest_solution
from robot.brand_pose import BrandPoseError, brand_pose
from robot.chain_cell import ChainCell
from robot.grasps import ProductGeometry, TwoFingerTool, plan_two_finger
from robot.perception import BrandDetection, Perceiver, Perception
from robot.reach import ArmMount, Tote, check_suction, check_two_finger
from robot.sim_camera import CellCamera
from robot.sim_cell import SimCell
from robot.suction_points import SuctionParams, SuctionPoses, SuctionTool, suction_points, suction_poses

LIFT_MM = 150.0
HOLD_S = 0.5
LIFTED_FRACTION = 0.9  # a held product sags a little in soft contacts
PRESS_MM = 3.0  # the cup pressed into the surface, so its lip seals
TOOLS = ("two-finger", "suction")


@dataclass(frozen=True)
class PickOutcome:
    """What one attempt did: the ``tool``, the product ``instance`` it aimed at (None: nothing to aim at), whether
    it ``succeeded`` (from the physics), the ``stage`` it ended in (``perceive``, ``plan``, ``check``, ``move``,
    ``held``), why it failed, how far the aimed-at product rose (mm), what the tool's own sensor said at the end
    (the gripper's object detected, the suction's well attached) and the wall time of each stage (s)."""

    tool: str
    instance: int | None
    success: bool
    stage: str
    reason: str | None = None
    lifted_mm: float = 0.0
    tool_says_held: bool = False
    seconds: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class CellPlanner:
    """The cell's geometry as the planners need it, from a :class:`SimCell`'s layout: both arms' mounts, the tools
    and the cluttered tote."""

    gripper_mount: ArmMount
    suction_mount: ArmMount
    gripper: TwoFingerTool
    suction: SuctionTool
    tote: Tote
    suction_params: SuctionParams

    @classmethod
    def of(cls, cell: ChainCell) -> CellPlanner:
        lay = cell.layout
        tote = lay.cluttered_tote
        return cls(
            ArmMount(lay.T_world_ur5_base, lay.T_flange_gripper, name="UR5", clearance=cell.ur5.clearance),
            ArmMount(
                lay.T_world_ur3_base,
                lay.T_flange_cup,
                ik=functools.partial(nearest_solution, model=UR3),
                name="UR3",
                clearance=cell.ur3.clearance,
            ),
            TwoFingerTool(
                stroke_mm=lay.gripper.stroke_mm,
                finger_width_mm=lay.gripper.pad_mm[0],
                T_flange_tcp=lay.T_flange_gripper,
            ),
            SuctionTool(cup_radius_mm=lay.cup_radius_mm, T_flange_tcp=lay.T_flange_cup),
            Tote(tote.T_world_tote, (float(tote.inner_mm[0]), float(tote.inner_mm[1]), float(tote.inner_mm[2]))),
            SuctionParams(window_mm=2 * lay.cup_radius_mm),  # the surface the cup's lip must seal on
        )


Timer = Callable[[str], None]


def _stopwatch() -> tuple[dict[str, float], Timer]:
    seconds: dict[str, float] = {}
    last = [time.perf_counter()]

    def lap(stage: str) -> None:
        now = time.perf_counter()
        seconds[stage] = seconds.get(stage, 0.0) + now - last[0]
        last[0] = now

    return seconds, lap


def _look(camera: CellCamera, perceiver: Perceiver) -> tuple[Perception, NDArray[np.uint16]]:
    rgbd = camera.capture()
    return perceiver.perceive(rgbd.colour, rgbd.depth, camera.intrinsics), rgbd.depth


def _aimed_at(detection: BrandDetection, T_world_brand: NDArray[np.float64], cell: SimCell) -> int | None:
    """The product instance a brand detection lies on: its own where perception knows it (ground truth), else the
    product of that slug whose centre is nearest the brand name (an FCN names products, not instances)."""
    if detection.instance is not None:
        return detection.instance
    poses = cell.object_poses()
    same = [i for i, p in cell.products.items() if p.slug == detection.product_slug]
    if not same:
        return None
    return min(same, key=lambda i: float(np.linalg.norm(poses[i][:3, 3] - T_world_brand[:3, 3])))


def _result(cell: SimCell, tool: str, instance: int | None, z0: float, seconds: dict[str, float]) -> PickOutcome:
    """The outcome from the physics: which product the tool holds and how far it rose."""
    sim_tool = "gripper" if tool == "two-finger" else "suction"
    held = cell.held_by(sim_tool)
    says = cell.gripper.object_detected if tool == "two-finger" else cell.suction.well_attached
    poses = cell.object_poses()
    if instance is None and len(held) == 1:
        instance = next(iter(held))
    lifted = float(poses[instance][2, 3] - z0) if instance is not None and instance in poses else 0.0
    if instance is not None and instance in held and lifted >= LIFTED_FRACTION * LIFT_MM:
        return PickOutcome(tool, instance, True, "held", None, lifted, says, seconds)
    reason = "nothing held" if not held else "dropped" if instance in held else f"held {sorted(held)} instead"
    return PickOutcome(tool, instance, False, "held", reason, lifted, says, seconds)


def two_finger_pick(
    cell: SimCell,
    camera: CellCamera,
    perceiver: Perceiver,
    products: Mapping[str, ProductGeometry],
    target: int | None = None,
    planner: CellPlanner | None = None,
) -> PickOutcome:
    """The UR5 picks a product by its brand name: the best-scoring brand detection (of ``target``'s product when
    given) whose grasp plans and passes the checks is tried; ``products``: geometry by slug."""
    planner = planner or CellPlanner.of(cell)
    seconds, lap = _stopwatch()
    perception, depth = _look(camera, perceiver)
    lap("perceive")
    slugs = {i: p.slug for i, p in cell.products.items()}
    brands = sorted(perception.brands, key=lambda b: -b.score)
    if target is not None:
        brands = [
            b for b in brands if (b.instance == target if b.instance is not None else b.product_slug == slugs[target])
        ]
    if not brands:
        return PickOutcome("two-finger", target, False, "perceive", "no brand name seen", seconds=seconds)
    reasons, stage = [], "plan"
    for detection in brands:
        product = products.get(detection.product_slug)
        if product is None:
            reasons.append(f"{detection.product_slug}: not in the catalog")
            continue
        try:
            pose = brand_pose(detection, depth, camera.intrinsics, camera.T_world_cam)
        except BrandPoseError as e:
            reasons.append(f"{detection.product_slug}: brand pose: {e}")
            continue
        plan = plan_two_finger(pose, product, planner.gripper)
        if plan.grasp is None:
            reasons.append(f"{detection.product_slug}: {plan.reason}")
            continue
        check = check_two_finger(
            plan.grasp, planner.gripper, planner.tote, planner.gripper_mount, cell.ur5.actual_joints()
        )
        if not check.ok:
            reasons.append(f"{detection.product_slug}: {check.reason}")
            stage = "check"
            continue
        grasp = plan.grasp.flipped() if check.flipped else plan.grasp
        lap("plan")
        instance = _aimed_at(detection, pose.T_world_brand, cell) if target is None else target
        z0 = float(cell.object_poses()[instance][2, 3]) if instance is not None else 0.0
        try:
            cell.gripper.activate()
            cell.gripper.open()
            cell.ur5.move_pose(cell.flange_for("gripper", grasp.T_world_pregrasp_tcp))
            cell.ur5.move_linear(cell.flange_for("gripper", grasp.T_world_tcp))
            cell.gripper.close()
            cell.ur5.move_linear(cell.flange_for("gripper", grasp.T_world_lift_tcp))
            cell.wait(HOLD_S)
        except ArmError as e:
            lap("move")
            return PickOutcome("two-finger", instance, False, "move", str(e), seconds=seconds)
        lap("move")
        return _result(cell, "two-finger", instance, z0, seconds)
    lap("plan")
    return PickOutcome("two-finger", target, False, stage, "; ".join(reasons[:3]), seconds=seconds)


def suction_pick(
    cell: SimCell,
    camera: CellCamera,
    perceiver: Perceiver,
    target: int | None = None,
    planner: CellPlanner | None = None,
) -> PickOutcome:
    """The UR3 picks a product by suction: on the object mask of ``target`` (else on each object seen, the largest
    first), the best suction point that passes the checks is tried, the cup pressed in, lifted and held."""
    planner = planner or CellPlanner.of(cell)
    seconds, lap = _stopwatch()
    perception, depth = _look(camera, perceiver)
    lap("perceive")
    objects = [o for o in perception.objects if target is None or o.instance == target]
    if not objects:
        return PickOutcome("suction", target, False, "perceive", "no object seen", seconds=seconds)
    # the largest object first, then the next: one without a flat point, or whose points all fail the checks,
    # must not end the attempt while another object in the tote can be picked
    objects.sort(key=lambda o: -int(o.mask.sum()))
    reasons: list[str] = []
    stage, aimed = "plan", objects[0].instance
    for obj in objects:
        points = suction_points(depth, camera.intrinsics, obj.mask, camera.T_world_cam, planner.suction_params)
        label = f"object {obj.instance}" if obj.instance is not None else f"a {int(obj.mask.sum())} px object"
        if not points:
            reasons.append(f"{label}: no flat, level point away from edges")
            continue
        for point in points:
            poses = suction_poses(point, lift_mm=LIFT_MM, press_mm=PRESS_MM)
            check = check_suction(poses, planner.suction, planner.tote, planner.suction_mount, cell.ur3.actual_joints())
            if not check.ok:
                reasons.append(f"{label}: {check.reason}")
                stage, aimed = "check", obj.instance
                continue
            lap("plan")
            return _suck(cell, obj.instance, poses.turned(check.turned_deg), seconds, lap)
    lap("plan")
    return PickOutcome("suction", aimed, False, stage, "; ".join(reasons[:3]), seconds=seconds)


def _suck(
    cell: SimCell, instance: int | None, poses: SuctionPoses, seconds: dict[str, float], lap: Timer
) -> PickOutcome:
    """The UR3's motion for one checked suction point: above it, vacuum on, pressed in, a pause, the lift, the hold;
    the outcome from the physics."""
    z0 = float(cell.object_poses()[instance][2, 3]) if instance is not None else 0.0
    if instance is not None:
        cell.suction.expect(cell.products[instance].slug)
    try:
        cell.ur3.move_pose(cell.flange_for("suction", poses.T_world_pre_tcp))
        cell.suction.vacuum_on()
        cell.ur3.move_linear(cell.flange_for("suction", poses.T_world_tcp))
        cell.wait(0.1)
        cell.ur3.move_linear(cell.flange_for("suction", poses.T_world_lift_tcp))
        cell.wait(HOLD_S)
    except ArmError as e:
        lap("move")
        cell.suction.vacuum_off()
        return PickOutcome("suction", instance, False, "move", str(e), seconds=seconds)
    lap("move")
    outcome = _result(cell, "suction", instance, z0, seconds)
    cell.suction.vacuum_off()
    return outcome
