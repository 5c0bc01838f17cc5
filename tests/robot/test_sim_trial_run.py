"""Placement trials in the simulated cell, physics and all: outcomes come from the evidence (a product knocked out
of the fingers is a failed pick whatever the machine believed), a scene is cleared top-most first and replays the
same, routes are tried on a twin before the arm moves."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np
import pytest

from robot.brand_pose import BrandPose
from robot.cell_scene import CellObject, load_scene
from robot.cell_spec import default_cell
from robot.hardware import GripperError
from robot.place_route import plan_route
from robot.sim_camera import CellCamera
from robot.sim_cell import SimCell
from robot.sim_evidence import DROP_MM, TrialEvidence
from robot.sim_placement import SimPlacementCell
from robot.sim_suction_chain import SuctionChain
from robot.sim_tools import SimGripper
from robot.sim_trial_object import BrandSeen, TrialObject
from robot.sim_trial_run import run_scene, run_trial
from robot.trial_record import Method, Stage, TrialRecord
from tests.robot.trial_scenes import GEOMETRY, CopiesAlike, clutter_spec, resting_object, truth_perceiver


@pytest.fixture(scope="module")
def cell() -> SimCell:
    return SimCell()


def _scene(
    cell: SimCell, objects: Sequence[tuple[CellObject, str]], method: Method
) -> list[tuple[int, bool, dict[str, bool | None], object]]:
    specs = [clutter_spec(method, o.instance, facing, ("A1", "B2")[o.instance - 1]) for o, facing in objects]
    records = run_scene(cell, [o for o, _ in objects], specs, default_cell(), truth_perceiver, GEOMETRY, seed=3)
    return [
        (r.instance, r.retry, r.outcomes_json(), r.final_T_world_obj and np.round(r.final_T_world_obj, 6).tolist())
        for r in records
    ]


def _lone_iris_trial(cell: SimCell) -> TrialRecord:
    """The baseline's trial of one demo-iris lying brand up in the middle of the cluttered tote."""
    objects = [resting_object(1, "demo-iris", "up", 0.0, 0.0, 20.0)]
    return run_trial(cell, objects, clutter_spec(Method.baseline, 1), default_cell(), truth_perceiver, GEOMETRY)


def test_a_scene_is_cleared_top_most_first_and_replays_the_same(cell: SimCell) -> None:
    # two boxes lying on their faces: the iris brand down, the juno brand up and (85 mm deep) the higher one
    objects = [
        (resting_object(1, "demo-iris", "down", 80.0, 30.0, 40.0), "down"),
        (resting_object(2, "demo-juno", "up", -90.0, 10.0, -15.0), "up"),
    ]
    first = _scene(cell, objects, Method.active)
    assert [i for i, retry, *_ in first if not retry] == [2, 1]  # the top-most first
    juno = next(o for i, r, o, _ in first if i == 2 and not r)
    assert juno == {"first_pick": True, "second_pick": True, "place": True}
    assert _scene(cell, objects, Method.active) == first  # reseeded per scene: the same trials again


def test_the_baseline_does_not_attempt_a_brand_down_object(cell: SimCell) -> None:
    record = run_trial(
        cell,
        [resting_object(1, "demo-iris", "down", 0.0, 0.0, 0.0)],
        clutter_spec(Method.baseline, 1, "down"),
        default_cell(),
        truth_perceiver,
        GEOMETRY,
    )
    assert not record.attempted and record.outcomes == {Stage.pick: None, Stage.place: None}
    assert record.sim_seconds == 0.0 and record.transitions == ()


def test_a_product_knocked_out_of_the_fingers_is_a_failed_pick(cell: SimCell, monkeypatch: pytest.MonkeyPatch) -> None:
    """The machine sees its gripper close on the product; the evidence sees it leave the fingers on the way."""
    shoved: list[float] = []
    start = TrialEvidence.start

    def start_then_shove(self: TrialEvidence, stage: str) -> None:
        start(self, stage)
        if stage == "pick":

            def shove() -> None:
                shoved.append(self.cell.time_s)
                self.cell.push(self.instance, (0.0, 0.0, -400.0))

            self.cell.watch(0.05, shove)

    monkeypatch.setattr(TrialEvidence, "start", start_then_shove)
    record = _lone_iris_trial(cell)
    assert shoved, "the shove never ran"
    assert record.outcomes[Stage.pick] is False and record.outcomes[Stage.place] is False
    held = record.traces["held.pick"]
    assert held[0][1] == 1.0 and held[-1][1] == 0.0  # held at the lift, gone before the bin
    assert record.failure is not None
    assert all(t.t_s >= 0.0 and str(t.t_s) != "-0.0" for t in record.transitions)
    assert DROP_MM > 0


def test_a_pick_lost_while_the_gripper_still_feels_it_is_named_in_the_failure(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A sensor that believes it holds: the machine carries on to the place; the failure says the gripper lost the
    object and when, before where it ended."""
    start = TrialEvidence.start

    def start_then_shove(self: TrialEvidence, stage: str) -> None:
        start(self, stage)
        if stage == "pick":
            self.cell.watch(0.05, lambda: self.cell.push(self.instance, (0.0, 0.0, -400.0)))

    monkeypatch.setattr(TrialEvidence, "start", start_then_shove)
    monkeypatch.setattr(SimPlacementCell, "grasp_detected", lambda self: True)
    record = _lone_iris_trial(cell)
    assert record.outcomes[Stage.pick] is False
    assert record.failure is not None and record.failure.startswith("the gripper lost the object at t = ")
    assert "; then place: " in record.failure
    lost_s = float(record.failure.split("t = ")[1].split(" s")[0])
    assert 0.0 < lost_s < record.sim_seconds


def test_fingers_still_creeping_at_the_close_timeout_are_judged_by_the_object_signal(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The Robotiq's close times out with the fingers on the product (it turns a little between them): no failed
    motion, the object signal says it is held and the trial goes on to the place."""
    close = SimGripper.close
    timed_out: list[bool] = []

    def close_then_time_out(self: SimGripper, speed: float = 1.0, force: float = 0.5) -> bool:
        close(self, speed, force)
        timed_out.append(True)
        raise GripperError(f"fingers did not stop within 2.6 s (opening {self.opening_mm:.1f} mm)")

    monkeypatch.setattr(SimGripper, "close", close_then_time_out)
    record = _lone_iris_trial(cell)
    assert timed_out
    assert record.failure is None and record.outcomes == {Stage.pick: True, Stage.place: True}


def test_an_object_that_shifts_in_the_tool_and_is_held_again_is_no_drop(cell: SimCell) -> None:
    """The drift that counts as a drop is measured from where the tool last held the object: it may turn a little
    in the fingers (a hand-over) and be held again; moving DROP_MM while nothing holds it is a drop."""
    objects = [resting_object(1, "demo-iris", "up", 0.0, 0.0, 20.0)]
    camera = load_scene(cell, objects, np.random.default_rng(0))
    try:
        sim = SimPlacementCell(
            cell, camera, truth_perceiver(camera, {1: "demo-iris"}), GEOMETRY, default_cell(), 1, "A1"
        )
        adr = int(cell.model.jnt_qposadr[cell.model.body_jntadr[cell.body_of(1)]])

        def shift(mm: float) -> None:
            cell.data.qpos[adr] += mm / 1000.0
            mujoco.mj_forward(cell.model, cell.data)

        evidence = sim.evidence
        assert isinstance(evidence, TrialEvidence)
        evidence.start("pick")
        held = frozenset({1})
        assert evidence.held("pick", held)
        shift(0.7 * DROP_MM)
        assert evidence.held("pick", held)  # turned in the fingers, still between both pads
        shift(0.7 * DROP_MM)
        assert evidence.held("pick", frozenset())  # a flicker: 1.4 DROP_MM from the lift, 0.7 from the last hold
        shift(DROP_MM)
        assert not evidence.held("pick", frozenset())  # gone from the tool
    finally:
        camera.close()


def test_a_place_out_of_reach_is_refused_before_the_arm_moves(cell: SimCell) -> None:
    cell.reset([])
    before = cell.ur5.actual_joints()
    grasp = np.eye(4)
    grasp[:3, :3] = np.diag([1.0, -1.0, -1.0])
    grasp[:3, 3] = (0.0, 0.0, 150.0)
    far = np.eye(4)
    far[:3, 3] = (-3000.0, 670.0, 150.0)
    route = plan_route(cell.ur5, cell.layout.T_flange_gripper, grasp, grasp, grasp, far, cell.layout.ur5_home_joints)
    assert isinstance(route, str) and ("reach" in route or "carry" in route)
    np.testing.assert_array_equal(cell.ur5.actual_joints(), before)


@pytest.mark.parametrize(
    ("slug", "ur5_takes_along", "expected"),
    [
        ("demo-galaxia", True, [-90.0, 0.0]),  # along the tote's long side first
        ("demo-galaxia", False, [0.0, -90.0]),  # the UR5 refuses it along: across, which fits (175 mm in 200)
        ("demo-meridian", False, [-90.0, 0.0]),  # across would not fit (200 mm in 200): along all the same
    ],
)
def test_a_set_down_heading_fits_the_tote_and_the_ur5_can_grasp_at_it(
    cell: SimCell, slug: str, ur5_takes_along: bool, expected: list[float]
) -> None:
    # a box lying brand up, its text (its width) along world x, held by the cup straight down on the brand face
    objects = [resting_object(1, slug, "up", 0.0, 0.0, 0.0)]
    camera = load_scene(cell, objects, np.random.default_rng(0))
    try:
        sim = SimPlacementCell(cell, camera, truth_perceiver(camera, {1: slug}), GEOMETRY, default_cell(), 1, "A1")
        T_world_obj = objects[0].T_world_obj
        T_tcp = np.diag([1.0, -1.0, -1.0, 1.0])  # pointing down, heading world x
        T_tcp[:3, 3] = T_world_obj[:3, 3] + (0.0, 0.0, GEOMETRY[slug].size_mm["depth"] / 2)
        sim._long_axis_tcp = T_tcp[:3, :3].T @ T_world_obj[:3, 0]
        sim._T_tcp_brand = np.linalg.inv(T_tcp) @ T_world_obj @ GEOMETRY[slug].obj_to_brand()
        asked: list[np.ndarray] = []

        def ur5(T_world_brand: np.ndarray) -> bool:
            asked.append(T_world_brand)
            along = abs(float(T_world_brand[1, 0])) > 0.9  # the text (the long side) along world y
            return along == ur5_takes_along

        sim.second_pick_possible = ur5  # type: ignore[method-assign]
        floor = [float(v) for v in cell.layout.uncluttered_tote.T_world_tote[:3, 3]]
        assert sim.set_down_turns(T_tcp, floor) == expected
        # asked about the brand name where it will lie: face up on the floor, the box's depth above it
        assert asked and all(abs(T[2, 3] - floor[2] - GEOMETRY[slug].size_mm["depth"]) < 1.0 for T in asked)
        assert all(float(T[2, 2]) > 0.99 for T in asked)
    finally:
        camera.close()


def test_an_object_knocked_off_the_cup_as_it_is_presented_is_sucked_again(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch
) -> None:
    present = SuctionChain._present
    knocked: list[float] = []

    def knock_then_present(self: SuctionChain) -> str:
        if not knocked:  # the first presentation only: the object pulled off the cup, back into the tote
            sim = self.cell
            assert isinstance(sim, SimCell)
            knocked.append(sim.time_s)
            sim.push(self.instance, (0.0, 0.0, -40.0))
            sim.wait(0.2)
            sim.push(self.instance, (0.0, 0.0, 0.0))
            sim.wait(0.5)
        return present(self)

    monkeypatch.setattr(SuctionChain, "_present", knock_then_present)
    record = run_trial(
        cell,
        [resting_object(1, "demo-iris", "up", 0.0, 0.0, 20.0)],
        clutter_spec(Method.active, 1),
        default_cell(),
        truth_perceiver,
        GEOMETRY,
    )
    assert knocked
    steps = [(t.source, t.target, t.reason) for t in record.transitions]
    assert ("check_presented", "perceive_object", "the cup lost the object while presenting it: try 2") in steps
    assert [s for s, _, _ in steps].count("suction_pick") == 2  # sucked again, from the tote it fell back into
    assert record.outcomes[Stage.place] is True, record.failure


def test_the_ur3_leaves_a_hand_over_only_once_the_ur5_has_placed_the_object(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a flat box lying brand down: turned cup-up and taken off the cup by the UR5 (Fig. 3c); the UR3's way home
    # from there turns its wrist half round, and made at once the cup sweeps up through the box in the fingers
    ur3_home = SimPlacementCell._ur3_home
    apart_mm: list[float] = []

    def spy(self: SimPlacementCell) -> None:
        if self._leave_hand_over is not None and self.where != "air":
            obj = self.cell.object_poses()[self.instance][:3, 3]
            apart_mm.append(float(np.linalg.norm(obj - self.cell.T_world_tcp("suction")[:3, 3])))
        ur3_home(self)

    monkeypatch.setattr(SimPlacementCell, "_ur3_home", spy)
    record = run_trial(
        cell,
        [resting_object(1, "demo-equinox", "down", 0.0, 0.0, 30.0)],
        clutter_spec(Method.active, 1, "down"),
        default_cell(),
        truth_perceiver,
        GEOMETRY,
    )
    assert any("held up cup-up for the UR5" in t.reason for t in record.transitions)
    assert len(apart_mm) == 1 and apart_mm[0] > 500.0  # the box in its bin, far from the cup, when the UR3 left
    assert record.outcomes[Stage.second_pick] is True and record.outcomes[Stage.place] is True, record.failure


def _brand_xy(found: object) -> np.ndarray:
    assert isinstance(found, BrandSeen), found
    return found.pose.T_world_brand[:2, 3]


def _two_juno(cell: SimCell, x1_mm: float, x2_mm: float) -> tuple[CellCamera, SimPlacementCell]:
    """Two demo-juno lying brand up at x1, x2 (world, mm; y 0), the trial's the first, seen by the copy-blind
    perceiver that favours the second's brand name."""
    objects = [
        resting_object(1, "demo-juno", "up", x1_mm, 0.0, 0.0),
        resting_object(2, "demo-juno", "up", x2_mm, 0.0, 0.0),
    ]
    camera = load_scene(cell, objects, np.random.default_rng(0))
    perceiver = CopiesAlike(truth_perceiver(camera, {1: "demo-juno", 2: "demo-juno"}), 2)
    return camera, SimPlacementCell(cell, camera, perceiver, GEOMETRY, default_cell(), 1, "A1")


@pytest.mark.parametrize("told_apart", [True, False])
def test_of_two_copies_the_fcn_cannot_tell_apart_the_second_pick_takes_the_one_in_the_uncluttered_tote(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch, told_apart: bool
) -> None:
    # a Duplicated-2 trial with the FCN: its copy set down in the uncluttered tote (centred at x = 330 mm in the
    # paper's cell, both totes' floors at z = 0), the other still in the cluttered one, both in the view above the
    # uncluttered tote; the other's brand name the more confident. Taken, it planned a grasp 235 mm beyond the
    # uncluttered tote's wall ("finger +y hits the tote's -x wall"), or at the other's reading direction ("too wide")
    if not told_apart:
        monkeypatch.setattr(TrialObject, "_outside_its_tote", lambda self, pose, held_up=False: None)
    camera, sim = _two_juno(cell, 330.0, 90.0)
    try:
        sim.where = "uncluttered"
        camera.T_world_cam = sim.uncluttered_view()
        at = _brand_xy(sim.find_brand().item)
        mine_xy, other_xy = (cell.object_poses()[i][:2, 3] for i in (1, 2))
        assert np.linalg.norm(at - (mine_xy if told_apart else other_xy)) < 40.0, (at, mine_xy, other_xy)
    finally:
        camera.close()


@pytest.mark.parametrize("told_apart", [True, False])
def test_of_two_copies_side_by_side_in_the_clutter_the_brand_name_on_the_picked_ones_mask_is_its_own(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch, told_apart: bool
) -> None:
    # the first pick of a Duplicated-2 trial with the FCN: the brand name that decides how the object is set down
    # (turned so that the UR5 can take it) must be on the object the cup takes, not on its copy beside it
    if not told_apart:
        monkeypatch.setattr("robot.sim_trial_object._mostly_on", lambda brand, mask: True)
    camera, sim = _two_juno(cell, -90.0, 90.0)
    try:
        assert sim.find_object().item is not None
        at = _brand_xy(sim.brand_up_in_clutter)
        mine_xy, other_xy = (cell.object_poses()[i][:2, 3] for i in (1, 2))
        assert np.linalg.norm(at - (mine_xy if told_apart else other_xy)) < 40.0, (at, mine_xy, other_xy)
    finally:
        camera.close()


def test_held_up_on_the_cup_only_a_brand_name_within_the_products_reach_of_the_cup_is_the_objects(
    cell: SimCell,
) -> None:
    # lifted clear of the clutter (or held up for the UR5), the object hangs on the cup: the copy still lying in
    # the tote, seen from above too, is farther from the cup than the product's diagonal (demo-juno: 164 mm)
    camera, sim = _two_juno(cell, -90.0, 90.0)
    try:
        near, lying = np.eye(4), np.eye(4)
        near[:3, 3] = cell.T_world_tcp("suction")[:3, 3] - (0.0, 0.0, 60.0)
        lying[:3, 3] = cell.object_poses()[2][:3, 3]

        def at(T: np.ndarray) -> BrandPose:
            return BrandPose("demo-juno", T, 0.5, 1.0, 100)

        assert sim._outside_its_tote(at(near), held_up=True) is None
        assert "from the cup (another copy)" in (sim._outside_its_tote(at(lying), held_up=True) or "")
        assert sim._outside_its_tote(at(lying)) is None  # lying in the cluttered tote, where the trial's object is
    finally:
        camera.close()
