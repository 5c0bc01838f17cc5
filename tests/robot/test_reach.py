"""Grasp checks before a try: the UR5's inverse kinematics along the grasp's poses and lines, and the tool's sweep
against the tote's walls and floor (capture's default cell: the tote's floor 450 mm in front of the base)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from capture.cell import HOME_JOINTS_RAD, Cell
from capture.kinematics import IKResult, forward_kinematics, nearest_solution
from robot.grasps import TwoFingerGrasp, TwoFingerTool, plan_two_finger, translation
from robot.pick import CellPlanner
from robot.reach import (
    ArmMount,
    GraspCheck,
    Tote,
    check_reach,
    check_suction,
    check_two_finger,
    sweep_collision,
)
from robot.shelf_bins import ShelfBin, plan_grasp_into_bin
from robot.sim_cell import SimCell
from robot.sim_suction_chain import SUCTION_APPROACHES
from robot.suction_points import SuctionPoint, SuctionTool, suction_poses
from tests.robot.test_grasps import JUNO, _measured, _product
from tests.robot.test_perception import Thing, brand_up_box, camera_above

TOOL = TwoFingerTool()
TOTE = Tote()  # synth's tote: 400 × 300 × 150 mm inside, its floor's centre the world origin
T_WORLD_BASE: NDArray[np.float64] = np.asarray(np.linalg.inv(Cell().T_base_tote), np.float64)
UR5 = ArmMount(T_WORLD_BASE, TOOL.T_flange_tcp)


def _grasp(thing: Thing, shelf_bin: ShelfBin | None = None) -> TwoFingerGrasp:
    camera = camera_above(0.7 * thing.T_world_obj[0, 3], 0.7 * thing.T_world_obj[1, 3])
    brand, product = _measured(thing, "demo-juno", camera), _product(thing, "demo-juno")
    plan = (
        plan_two_finger(brand, product) if shelf_bin is None else plan_grasp_into_bin(brand, product, TOOL, shelf_bin)
    )
    assert plan.grasp is not None, plan.reason
    return plan.grasp


def test_a_grasp_in_the_middle_of_the_tote_is_reachable_and_clear() -> None:
    grasp = _grasp(brand_up_box(JUNO, yaw_deg=20.0))
    check = check_two_finger(grasp, TOOL, TOTE, UR5, HOME_JOINTS_RAD)
    assert check.ok and check.reason is None and check.failure is None
    names = [name for name, _ in check.joints]
    assert names == ["pre-grasp", "grasp", "lift"]
    q = dict(check.joints)["grasp"]
    np.testing.assert_allclose(T_WORLD_BASE @ forward_kinematics(q) @ TOOL.T_flange_tcp, grasp.T_world_tcp, atol=1e-6)


def test_fingers_that_would_hit_the_wall_are_refused_naming_the_wall() -> None:
    # the box touches the +x wall; turned 90° its text's height, across which the fingers close, runs along x
    touching = brand_up_box(JUNO, yaw_deg=90.0, x_mm=200.0 - JUNO[2] / 2)
    check = check_two_finger(_grasp(touching), TOOL, TOTE, UR5, HOME_JOINTS_RAD)
    assert not check.ok and check.failure == "collision" and check.reason is not None
    assert check.reason.startswith("pre-grasp → grasp: finger") and "+x wall" in check.reason
    # touching the same wall with the fingers closing along it: they stay clear
    along = brand_up_box(JUNO, yaw_deg=0.0, x_mm=200.0 - JUNO[0] / 2 - 1.0)
    assert check_two_finger(_grasp(along), TOOL, TOTE, UR5, HOME_JOINTS_RAD).ok
    # near the -y wall, fingers across y: the -y wall
    near_y = brand_up_box(JUNO, yaw_deg=0.0, y_mm=-150.0 + JUNO[2] / 2 + 2.0)
    reason = check_two_finger(_grasp(near_y), TOOL, TOTE, UR5, HOME_JOINTS_RAD).reason
    assert reason is not None and "-y wall" in reason


def test_fingertips_under_the_floor_are_refused() -> None:
    flat = (125.0, 20.0, 65.0)  # 20 mm deep: the grasp 10 mm above the floor, the pads reach 19 mm below it
    thing = brand_up_box(flat)
    plan = plan_two_finger(_measured(thing, "demo-flat"), _product(thing, "demo-flat"))
    assert plan.grasp is not None
    check = check_two_finger(plan.grasp, TOOL, TOTE, UR5, HOME_JOINTS_RAD)
    assert not check.ok and check.reason is not None and "floor" in check.reason


def test_an_unreachable_pose_is_refused_with_the_pose_named() -> None:
    far = ArmMount(T_WORLD_BASE @ translation((1500.0, 0.0, 0.0)), TOOL.T_flange_tcp)  # the tote 1.95 m away
    check = check_two_finger(_grasp(brand_up_box(JUNO)), TOOL, TOTE, far, HOME_JOINTS_RAD)
    assert not check.ok and check.failure == "reach"
    assert check.reason == "UR5 pre-grasp: out of reach: no inverse kinematics solution for the flange pose"


def test_an_unreachable_bin_is_refused_at_the_pre_place() -> None:
    shelf = ShelfBin((3000.0, 0.0, 300.0), (-1.0, 0.0, 0.0), (300.0, 250.0, 200.0))
    grasp = _grasp(brand_up_box(JUNO), shelf)
    check = check_two_finger(grasp, TOOL, TOTE, UR5, HOME_JOINTS_RAD)
    assert not check.ok and check.reason is not None and check.reason.startswith("UR5 pre-place: out of reach")
    assert [name for name, _ in check.joints] == ["pre-grasp", "grasp", "lift"]


def test_another_arms_ik_plugs_in_and_is_chained_from_the_previous_solution() -> None:
    calls: list[NDArray[np.float64]] = []

    def ur3(T_base_flange: NDArray[np.float64], current: NDArray[np.float64]) -> IKResult:
        calls.append(current.copy())
        if np.linalg.norm(T_base_flange[:3, 3]) > 450.0:  # a short arm's reach, in a stub
            return IKResult(None, "out of reach: beyond 450 mm")
        return nearest_solution(T_base_flange, current)

    grasp = _grasp(brand_up_box(JUNO))
    check = check_two_finger(grasp, TOOL, TOTE, ArmMount(T_WORLD_BASE, TOOL.T_flange_tcp, ur3, "UR3"), HOME_JOINTS_RAD)
    assert not check.ok and check.reason == "UR3 pre-grasp: out of reach: beyond 450 mm"
    calls.clear()
    close = ArmMount(T_WORLD_BASE @ translation((250.0, 0.0, 0.0)), TOOL.T_flange_tcp, ur3, "UR3")
    check = check_two_finger(grasp, TOOL, TOTE, close, HOME_JOINTS_RAD)
    assert check.ok, check.reason
    np.testing.assert_allclose(calls[0], HOME_JOINTS_RAD)
    np.testing.assert_allclose(calls[1], dict(check.joints)["pre-grasp"])  # the line starts where the arm is


def test_a_waypoint_out_of_reach_mid_line_is_refused() -> None:
    grasp = _grasp(brand_up_box(JUNO))
    top, bottom = grasp.T_world_pregrasp_tcp[2, 3], grasp.T_world_tcp[2, 3]

    def holed(T_base_flange: NDArray[np.float64], current: NDArray[np.float64]) -> IKResult:
        z = (T_WORLD_BASE @ T_base_flange @ TOOL.T_flange_tcp)[2, 3]
        if bottom + 10.0 < z < top - 10.0:
            return IKResult(None, "out of reach: a hole in the workspace")
        return nearest_solution(T_base_flange, current)

    check = check_reach(ArmMount(T_WORLD_BASE, TOOL.T_flange_tcp, holed), [
        ("pre-grasp", grasp.T_world_pregrasp_tcp, False),
        ("grasp", grasp.T_world_tcp, True),
    ], HOME_JOINTS_RAD)  # fmt: skip
    assert (
        not check.ok and check.reason == "UR5 the line pre-grasp → grasp (50%): out of reach: a hole in the workspace"
    )


def test_a_configuration_flip_mid_line_is_refused() -> None:
    grasp = _grasp(brand_up_box(JUNO))
    flips = iter(range(100))

    def flipping(T_base_flange: NDArray[np.float64], current: NDArray[np.float64]) -> IKResult:
        result = nearest_solution(T_base_flange, current)
        assert result.joints is not None
        return IKResult(result.joints + (math.pi / 2 if next(flips) == 2 else 0.0))

    arm = ArmMount(T_WORLD_BASE, TOOL.T_flange_tcp, flipping)
    check = check_two_finger(grasp, TOOL, TOTE, arm, HOME_JOINTS_RAD, try_flipped=False)
    assert not check.ok and check.failure == "reach"
    assert check.reason is not None and "configuration flip" in check.reason and "pre-grasp → grasp" in check.reason


def test_the_turned_twin_is_tried_when_the_wrist_cannot_turn_one_way() -> None:
    grasp = _grasp(brand_up_box(JUNO, yaw_deg=30.0))
    closing = grasp.T_world_tcp[:3, 1]

    def one_way(T_base_flange: NDArray[np.float64], current: NDArray[np.float64]) -> IKResult:
        y = (T_WORLD_BASE @ T_base_flange @ TOOL.T_flange_tcp)[:3, 1]
        if y @ closing > 0:
            return IKResult(None, "joint limits: the wrist cannot turn there")
        return nearest_solution(T_base_flange, current)

    check = check_two_finger(grasp, TOOL, TOTE, ArmMount(T_WORLD_BASE, TOOL.T_flange_tcp, one_way), HOME_JOINTS_RAD)
    assert check.ok and check.flipped
    plain = check_two_finger(
        grasp, TOOL, TOTE, ArmMount(T_WORLD_BASE, TOOL.T_flange_tcp, one_way), HOME_JOINTS_RAD, try_flipped=False
    )
    assert not plain.ok and plain.reason is not None and "wrist" in plain.reason


def _suction_point(x: float, z: float, tilt_deg: float) -> SuctionPoint:
    c, s = math.cos(math.radians(tilt_deg)), math.sin(math.radians(tilt_deg))
    normal = np.array([s, 0.0, c])  # tilted toward +x
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = [c, 0.0, -s], [0.0, 1.0, 0.0], normal, [x, 0.0, z]
    return SuctionPoint((0, 0), T, normal, 0.0, 30.0, tilt_deg, 1.0)


def test_suction_checks_the_cup_and_shaft_against_the_walls() -> None:
    tool = SuctionTool()
    arm = ArmMount(T_WORLD_BASE, tool.T_flange_tcp)
    ok = check_suction(suction_poses(_suction_point(0.0, 60.0, 0.0)), tool, TOTE, arm, HOME_JOINTS_RAD)
    assert ok.ok, ok.reason
    assert [name for name, _ in ok.joints] == ["pre-suction", "suction", "lift"]
    slanted = suction_poses(_suction_point(180.0, 50.0, 40.0))  # the shaft leans over the +x wall below the rim
    check = check_suction(slanted, tool, TOTE, arm, HOME_JOINTS_RAD)
    assert not check.ok and check.reason is not None
    assert check.reason.startswith("pre-suction → suction: suction") and "hits the tote's +x wall" in check.reason


def test_the_sweep_test_is_exact_for_a_part_crossing_the_rim_plane() -> None:
    """A finger moving down outside the rim only grazes the wall's top where its hull crosses the rim's height:
    its corners are outside the tote above the rim and inside below, but the segment between them is what hits."""
    finger = TOOL.parts(40.0)[:1]
    T_above = translation((215.0, 0.0, 260.0))
    T_inside = translation((150.0, 0.0, 80.0))
    assert sweep_collision(TOTE, finger, T_inside, T_inside) is None
    hit = sweep_collision(TOTE, finger, T_above, T_inside)  # the diagonal line passes through the wall's top
    assert hit is not None and "+x wall" in hit
    assert sweep_collision(TOTE, finger, translation((150.0, 0.0, 260.0)), T_inside) is None


def test_bad_mounts_and_totes_name_the_field() -> None:
    with pytest.raises(ValueError, match="T_world_base"):
        ArmMount(np.eye(3), TOOL.T_flange_tcp)
    with pytest.raises(ValueError, match="inner_size_mm"):
        Tote(inner_size_mm=(400.0, 0.0, 150.0))
    with pytest.raises(ValueError, match="current_joints"):
        check_reach(UR5, [], np.zeros(5))


def test_a_suction_pick_whose_arm_fails_one_way_is_tried_turned_about_the_cup() -> None:
    # an IK that refuses every flange pose whose x axis points along world -x: only a turned cup passes
    def choosy(T_base_flange: NDArray[np.float64], current: NDArray[np.float64]) -> IKResult:
        if (T_WORLD_BASE @ T_base_flange)[0, 0] < -0.9:
            return IKResult(None, "out of reach: this wrist cannot turn that way")
        return nearest_solution(T_base_flange, current)

    poses = suction_poses(_suction_point(0.0, 60.0, 0.0))
    tool = SuctionTool()
    mount = ArmMount(T_WORLD_BASE, tool.T_flange_tcp, choosy)
    assert (T_WORLD_BASE @ mount.flange_pose(poses.T_world_tcp))[0, 0] < -0.9  # the untouched poses are refused
    check = check_suction(poses, tool, TOTE, mount, HOME_JOINTS_RAD)
    assert check.ok and check.turned_deg == 90.0
    turned = poses.turned(check.turned_deg)
    np.testing.assert_allclose(turned.T_world_tcp[:3, 2], poses.T_world_tcp[:3, 2])  # the same axis, into the face
    np.testing.assert_allclose(turned.T_world_tcp[:3, 3], poses.T_world_tcp[:3, 3])
    np.testing.assert_allclose(turned.T_world_lift_tcp[:3, 3], poses.T_world_lift_tcp[:3, 3])
    # a refusal at every turn names the first
    never = ArmMount(T_WORLD_BASE @ translation((3000.0, 0.0, 0.0)), tool.T_flange_tcp)
    far = check_suction(poses, tool, TOTE, never, HOME_JOINTS_RAD)
    assert not far.ok and far.failure == "reach" and far.turned_deg == 0.0


def test_the_ur3_comes_from_above_to_a_far_face_whose_normal_line_meets_the_wall(sim_cell: SimCell) -> None:
    # a face on the cluttered tote's far (+y) side leaning 20° toward +x +y: out along its normal, the cup's approach
    # crosses the +y wall below the rim; straight down from above, with the cup already along the normal, it does not
    planner = CellPlanner.of(sim_cell)
    a = math.radians(20.0)
    normal = np.array([math.sin(a) / math.sqrt(2.0), math.sin(a) / math.sqrt(2.0), math.cos(a)])
    x = np.cross([0.0, 1.0, 0.0], normal)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(normal, x), normal, [0.0, 120.0, 80.0]
    point = SuctionPoint((0, 0), T, normal, 0.0, 30.0, 20.0, 1.0)

    def check(pre_mm: float, from_above: bool) -> GraspCheck:
        poses = suction_poses(point, pre_mm, 150.0, 3.0, from_above=from_above)
        return check_suction(poses, planner.suction, planner.tote, planner.suction_mount, sim_cell.ur3.actual_joints())

    along = check(100.0, False)
    assert not along.ok and along.reason is not None and "hits the tote's +y wall" in along.reason
    first = next(approach for approach in SUCTION_APPROACHES if check(*approach).ok)
    assert first == (100.0, True)  # the suction chain's second way, after the normal's
