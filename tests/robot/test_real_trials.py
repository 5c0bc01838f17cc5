"""Placement trials on a real cell through the simulated trial's own code, at the hardware's protocol boundaries
(:mod:`tests.robot.real_rig`): ur-rtde's interfaces answered as a controller answers them, the Robotiq URCap and the
RTDE vacuum IO as peer processes, a camera that sees the scene laid out, an operator at a scripted prompt."""

from __future__ import annotations

from collections.abc import Generator, Iterator
from typing import Any, cast

import numpy as np
import pytest

from capture.hardware import ArmError
from robot.cell_scene import CellObject, CellProduct
from robot.cell_spec import default_cell
from robot.hardware import GripperError
from robot.operator import OperatorStopped
from robot.perception import GroundTruthPerceiver, Perceiver
from robot.real_arm import CellFault, CheckedArm
from robot.real_cell import CellGripper
from robot.real_placement import RealPlacementCell
from robot.real_trials import run_real_scene
from robot.robotiq import GripperLinkError
from robot.sim_layout import SimCellLayout
from robot.sim_trial_run import TrialSpec
from robot.trial_record import Method, Stage, TrialRecord
from synth.poses import brand_rotation, resting_pose
from synth.products import demo_catalog
from tests.robot.real_rig import Rig, ScriptedOperator, real_rig
from tests.robot.trial_scenes import CopiesAlike

CATALOG = {
    p.slug: CellProduct(p.slug, p.shape, p.size_mm, p.brand_region.as_dict(), p.barcode_region.as_dict(), p.faces)
    for p in demo_catalog()
}
GEOMETRY = {slug: p.geometry for slug, p in CATALOG.items()}


@pytest.fixture
def rig(request: pytest.FixtureRequest) -> Iterator[Any]:
    """A factory of the real cell over fake peers: ``object_at`` where an object stops the closing fingers."""
    with real_rig(f"{request.node.nodeid}-a", 120.0) as holding, real_rig(f"{request.node.nodeid}-b", None) as empty:
        yield lambda object_at: holding if object_at is not None else empty


@pytest.fixture
def two_cameras(request: pytest.FixtureRequest) -> Iterator[Rig]:
    """The real cell with a camera over the uncluttered tote too."""
    with real_rig(request.node.nodeid, 120.0, uncluttered_camera=True) as rig:
        yield rig


def _obj(instance: int, slug: str, facing: str, x: float, y: float, yaw: float) -> CellObject:
    p = CATALOG[slug]
    assert p.brand_region is not None
    R = brand_rotation(p.shape, p.brand_region, facing, yaw)
    return CellObject(instance, p, resting_pose(p.shape, dict(p.size_mm), R, x, y))


def _run(rig: Rig, objects: list[CellObject], method: Method, answers: list[str]) -> tuple[list[TrialRecord], Any]:
    operator = ScriptedOperator(rig.tote, answers, {"s-1": objects})

    def perceiver_for(slugs: Any) -> Perceiver:  # the labels of what the camera that took the picture sees
        return GroundTruthPerceiver(lambda: rig.cameras.current.ground_truth(), dict(slugs))  # type: ignore[attr-defined]

    specs = [TrialSpec(method, "s-1", "single-1", o.instance, "up", "A1", 0, "fcn") for o in objects]
    records = run_real_scene(rig.cell, rig.cameras, objects, specs, default_cell(), perceiver_for, GEOMETRY, operator)
    return list(records), operator


def test_a_baseline_trial_on_the_real_cell_is_judged_by_the_gripper_and_the_operator(rig: Any) -> None:
    objects = [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)]
    r = rig(120.0)
    (record,), operator = _run(r, objects, Method.baseline, ["y", "y"])
    assert record.outcomes == {Stage.pick: True, Stage.place: True}, record.failure
    assert [t.target for t in record.transitions] == [
        "plan", "pick", "check_grasp", "place", "check_place", "placed"
    ]  # fmt: skip
    assert operator.asked[0].startswith("Is the scene laid out") and "in bin A1" in operator.asked[1]
    assert "demo-iris (object 1)" in operator.said[0]
    # the route ran on the controller: into the tote and the bin by lines, home by a joint move at the end
    kinds = [k for k, _ in r.ur5.calls]
    assert kinds.count("moveL") >= 4 and kinds[-1] == "moveJ"
    np.testing.assert_allclose(r.ur5.q, r.cell.layout.ur5_home_joints, atol=1e-9)
    assert not r.ur3.calls  # the baseline leaves the UR3 alone
    held = record.traces["held.pick"]
    assert len(held) >= 3 and all(h == 1.0 for _, h in held)  # sampled after every motion from lift to release
    assert set(record.keyframes) == {"perceive", "grasp", "lift", "place"}


def test_a_grasp_the_gripper_never_feels_gives_up_and_is_not_retried_once_gone(rig: Any) -> None:
    objects = [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)]
    (record, declined), operator = _run(rig(None), objects, Method.baseline, ["y", "n"])  # fingers close on nothing
    assert record.outcomes == {Stage.pick: False, Stage.place: False}
    assert record.failure == "grasp lost: gave up after 2 grasps"
    assert not any("in bin" in q for q in operator.asked)  # no place to confirm
    assert "still lie in the cluttered tote" in operator.asked[-1]  # answered no: no retry, stored as declined
    assert declined.retry and not declined.attempted and declined.failure is not None
    assert declined.failure.startswith("not retried")


def test_a_place_the_operator_does_not_confirm_fails_the_place_only(rig: Any) -> None:
    objects = [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)]
    (first, again), _ = _run(rig(120.0), objects, Method.baseline, ["y", "n", "y", "y"])
    assert first.outcomes == {Stage.pick: True, Stage.place: False}
    assert first.failure == "place: the operator saw it elsewhere or brand in"
    assert again.retry and again.outcomes == {Stage.pick: True, Stage.place: True}


def test_the_active_method_needs_a_camera_over_the_uncluttered_tote(rig: Any) -> None:
    """The cup attaches (the sensor reads a seal once the valve opens), the brand name was seen facing up, so the
    object is to be set down in the uncluttered tote: a cell without a camera there says so and gives up."""
    objects = [_obj(1, "demo-juno", "up", 0.0, 0.0, 0.0)]
    r = rig(120.0)
    (first, *_), _ = _run(r, objects, Method.active, ["y", "n"])
    assert first.outcomes[Stage.first_pick] is True
    assert first.failure is not None and "no camera over the uncluttered tote" in first.failure
    assert r.ur3.calls and not r.cell.suction.vacuum  # it sucked, and let go before the trial ended
    np.testing.assert_allclose(r.ur3.q, r.cell.layout.ur3_home_joints, atol=1e-9)


def test_the_active_method_sets_down_in_the_uncluttered_tote_and_looks_there(two_cameras: Rig) -> None:
    """With a camera over the uncluttered tote the active method runs the simulation's set-down on the real UR3 —
    the spot from that camera's depth, the descent, the vacuum off — and looks for the brand name there; the fakes
    move no object, so it sees none, goes back to the suction to present it again, and finds no object in that
    tote either: the trial fails there, its first pick held to the release."""
    objects = [_obj(1, "demo-juno", "up", 0.0, 0.0, 0.0)]
    (first, *_), _ = _run(two_cameras, objects, Method.active, ["y", "n"])
    states = [t.source for t in first.transitions]
    assert states == [
        "perceive_object", "plan_suction", "suction_pick", "check_suction", "present", "check_presented", "perceive",
        "perceive_object",
    ]  # fmt: skip
    assert "in the uncluttered tote" in first.transitions[4].reason
    assert first.transitions[6].reason.endswith("where it was set down: present it again")
    assert first.outcomes == {Stage.first_pick: True, Stage.second_pick: None, Stage.place: None}
    assert first.failure == "perceive object: no object of demo-juno seen"
    held = first.traces["held.first_pick"]
    assert held and all(h == 1.0 for _, h in held)


def test_a_move_the_planner_refuses_never_reaches_the_controller(rig: Any) -> None:
    r = rig(None)
    T = r.cell.ur5.actual_tcp_pose().copy()
    T[2, 3] = -900.0  # the flange through the table
    with pytest.raises(ArmError):
        r.cell.ur5.move_linear(T)
    assert r.ur5.calls == []


def test_an_arm_the_planner_will_not_send_home_goes_back_only_as_far_as_it_must(
    rig: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """How the trial's tidy gets an arm out of a bin: home refused where it stands, one move back (a line back
    along its line), home from there; a move the planner refused is no step of the way back."""
    r = rig(None)
    arm = r.cell.ur5
    home = np.asarray(r.cell.layout.ur5_home_joints, np.float64)
    arm.mark()
    T = arm.actual_tcp_pose().copy()
    T[0, 3] += 60.0
    arm.move_pose(T)
    T[2, 3] -= 80.0
    arm.move_linear(T)
    deep = arm.actual_joints()
    through = arm.actual_tcp_pose().copy()
    through[2, 3] = -900.0
    with pytest.raises(ArmError):  # refused: through the table; no step of the way back
        arm.move_linear(through)
    plan = CheckedArm.plan_joints

    def refuse_from_the_deep_point(self: CheckedArm, joints: Any) -> Any:
        if np.allclose(self._joints, deep) and np.allclose(joints, home):
            raise ArmError("link 4 would hit the shelf")
        return plan(self, joints)

    monkeypatch.setattr(CheckedArm, "plan_joints", refuse_from_the_deep_point)
    r.ur5.calls.clear()
    arm.go_home(home)
    assert [k for k, _ in r.ur5.calls] == ["moveL", "moveJ"]  # up the line it came down, then home
    np.testing.assert_allclose(r.ur5.q, home, atol=1e-9)


def test_an_interrupted_trial_stops_the_arms_and_moves_nothing_more(rig: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    objects = [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)]
    r = rig(120.0)

    at: list[int] = []

    def interrupted(self: Any, plan: object) -> None:
        at.append(len(r.ur5.calls))  # Ctrl-C as the carry to the bin begins
        raise KeyboardInterrupt

    monkeypatch.setattr(RealPlacementCell, "place", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _run(r, objects, Method.baseline, ["y"])
    assert at and [k for k, _ in r.ur5.calls[at[0] :]] == ["stopJ"]  # stopped; no way home, no release
    assert [k for k, _ in r.ur3.calls] == ["stopJ"]


def test_a_lost_controller_stops_the_run_unjudged(rig: Any) -> None:
    objects = [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)]
    r = rig(120.0)
    r.ur5.lose_connection_at = 3
    with pytest.raises(CellFault, match="connection to the controller was lost"):
        _run(r, objects, Method.baseline, ["y"])
    assert r.ur5.calls[-1][0] == "stopJ"


def test_an_operator_who_stops_at_the_place_question_keeps_the_trial(rig: Any) -> None:
    objects = [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)]
    r = rig(120.0)
    operator = ScriptedOperator(r.tote, ["y"], {"s-1": objects})  # then no answer (end of input)
    specs = [TrialSpec(Method.baseline, "s-1", "single-1", 1, "up", "A1", 0, "fcn")]

    def perceiver_for(slugs: Any) -> Perceiver:
        return GroundTruthPerceiver(r.tote.ground_truth, dict(slugs))

    records = run_real_scene(r.cell, r.cameras, objects, specs, default_cell(), perceiver_for, GEOMETRY, operator)
    record = next(records)
    assert record.outcomes == {Stage.pick: True, Stage.place: False}
    assert record.failure is not None and record.failure.startswith("place: not confirmed (no answer to: Is demo-iris")
    with pytest.raises(OperatorStopped):
        next(records)


def test_a_trial_whose_tidy_fails_is_kept_and_the_run_stops(rig: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    objects = [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)]
    r = rig(120.0)

    def stuck(self: Any) -> None:
        raise ArmError("ur5 cannot go home by itself: link 4 would hit the shelf")

    monkeypatch.setattr(RealPlacementCell, "tidy", stuck)
    operator = ScriptedOperator(r.tote, ["y", "y"], {"s-1": objects})
    specs = [TrialSpec(Method.baseline, "s-1", "single-1", 1, "up", "A1", 0, "fcn")]

    def perceiver_for(slugs: Any) -> Perceiver:
        return GroundTruthPerceiver(r.tote.ground_truth, dict(slugs))

    records = run_real_scene(r.cell, r.cameras, objects, specs, default_cell(), perceiver_for, GEOMETRY, operator)
    record = next(records)
    assert record.outcomes == {Stage.pick: True, Stage.place: True}  # judged before the tidy: stored, not rerun
    with pytest.raises(OperatorStopped, match="after the trial: ur5 cannot go home"):
        next(records)
    assert r.ur5.calls[-1][0] == "stopJ"


def test_the_gripper_is_activated_once_and_again_only_after_a_refusal() -> None:
    """The chains activate before every grasp; the Robotiq's reset-and-activate moves the fingers for seconds."""

    class Counting:
        activations = 0
        refuse = False
        object_detected = False
        opening_mm = 140.0

        def activate(self) -> None:
            self.activations += 1

        def open(self, speed: float = 1.0, force: float = 0.5) -> None:
            if self.refuse:
                raise GripperError("fault 7: not activated")

        def close(self, speed: float = 1.0, force: float = 0.5) -> bool:
            return False

        def move_to_mm(self, opening_mm: float, speed: float = 1.0, force: float = 0.5) -> int:
            return 0

    inner = Counting()
    gripper = CellGripper(inner)
    for _ in range(3):
        gripper.activate()
        gripper.open()
    assert inner.activations == 1
    inner.refuse = True
    with pytest.raises(GripperError):
        gripper.open()
    inner.refuse = False
    gripper.activate()
    assert inner.activations == 2

    class Unplugged(Counting):
        def open(self, speed: float = 1.0, force: float = 0.5) -> None:
            raise GripperLinkError("robotiq://10.0.0.2:63352: the gripper closed the connection after 'GET STA'")

    with pytest.raises(CellFault, match="closed the connection"):  # the socket, not a refusal: the cell's fault
        CellGripper(Unplugged()).open()


@pytest.mark.parametrize("favoured", [1, 2])
def test_of_two_copies_side_by_side_the_cup_goes_for_the_trials_copy_whichever_the_fcn_favours(
    two_cameras: Rig, favoured: int
) -> None:
    # a real cell does not track its objects: in the clutter it takes the object mask under the trial's copy's
    # brand name, and of two copies the better seen may be the other one; the one nearest where the operator laid
    # the trial's object is its own
    objects = [_obj(1, "demo-juno", "up", -90.0, 0.0, 0.0), _obj(2, "demo-juno", "up", 90.0, 0.0, 0.0)]
    operator = ScriptedOperator(two_cameras.tote, ["y", "n"], {"s-1": objects})

    def perceiver_for(slugs: Any) -> Perceiver:
        truth = GroundTruthPerceiver(lambda: two_cameras.cameras.current.ground_truth(), dict(slugs))  # type: ignore[attr-defined]
        return CopiesAlike(truth, favoured)

    specs = [TrialSpec(Method.active, "s-1", "duplicated-2", o.instance, "up", "A1", 0, "fcn") for o in objects]
    records = run_real_scene(
        two_cameras.cell, two_cameras.cameras, objects, specs, default_cell(), perceiver_for, GEOMETRY, operator
    )
    first = next(records)
    cast(Generator[TrialRecord, None, None], records).close()  # the first trial only
    assert first.instance == 1 and first.outcomes[Stage.first_pick] is True, first.failure
    lines = [pose for kind, pose in two_cameras.ur3.calls if kind == "moveL"]
    press = lines[0]  # the cup down onto the object: the UR3's first line (its end, base frame, m)
    T_world_ur3 = SimCellLayout.from_cell(default_cell()).T_world_ur3_base
    x_world = float((T_world_ur3 @ np.array([press[0] * 1000.0, press[1] * 1000.0, press[2] * 1000.0, 1.0]))[0])
    assert -160.0 < x_world < -20.0, x_world  # on the first copy (centred at x = -90 mm), not the second (+90)
