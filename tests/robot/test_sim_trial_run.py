"""Placement trials in the simulated cell, physics and all: outcomes come from the evidence (a product knocked out
of the fingers is a failed pick whatever the machine believed), a scene is cleared top-most first and replays the
same, routes are tried on a twin before the arm moves."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from robot.cell_scene import CellObject, CellProduct, load_scene
from robot.cell_spec import default_cell
from robot.hardware import GripperError
from robot.perception import GroundTruthPerceiver, Perceiver
from robot.place_route import Route, RouteArm, plan_route, run_pick
from robot.sim_camera import CellCamera
from robot.sim_cell import SimCell
from robot.sim_evidence import DROP_MM, TrialEvidence
from robot.sim_placement import SimPlacementCell
from robot.sim_suction_chain import SuctionChain
from robot.sim_tools import SimGripper
from robot.sim_trial_run import TrialSpec, run_scene, run_trial
from robot.trial_record import Method, Stage
from synth.poses import brand_rotation, resting_pose
from synth.products import demo_catalog

CATALOG = {
    p.slug: CellProduct(p.slug, p.shape, p.size_mm, p.brand_region.as_dict(), p.barcode_region.as_dict(), p.faces)
    for p in demo_catalog()
}
GEOMETRY = {slug: p.geometry for slug, p in CATALOG.items()}


def _obj(instance: int, slug: str, facing: str, x: float, y: float, yaw: float) -> CellObject:
    p = CATALOG[slug]
    assert p.brand_region is not None
    R = brand_rotation(p.shape, p.brand_region, facing, yaw)
    return CellObject(instance, p, resting_pose(p.shape, dict(p.size_mm), R, x, y))


def _pose(rows: Sequence[Sequence[float]]) -> np.ndarray:
    """A stored pose's top three rows (rounded) as a 4 × 4 pose, the rotation made orthonormal again."""
    T = np.eye(4)
    T[:3] = rows
    T[:3, :3] = np.linalg.svd(T[:3, :3])[0] @ np.linalg.svd(T[:3, :3])[2]
    return T


def _truth(camera: CellCamera, slugs: Mapping[int, str]) -> Perceiver:
    return GroundTruthPerceiver(camera.ground_truth, dict(slugs))


def _spec(method: Method, instance: int, facing: str = "up", bin_name: str = "A1") -> TrialSpec:
    return TrialSpec(method, "s", "clutter-3", instance, facing, bin_name, 0, "truth")


@pytest.fixture(scope="module")
def cell() -> SimCell:
    return SimCell()


def _scene(
    cell: SimCell, objects: Sequence[tuple[CellObject, str]], method: Method
) -> list[tuple[int, bool, dict[str, bool | None], object]]:
    specs = [_spec(method, o.instance, facing, ("A1", "B2")[o.instance - 1]) for o, facing in objects]
    records = run_scene(cell, [o for o, _ in objects], specs, default_cell(), _truth, GEOMETRY, seed=3)
    return [
        (r.instance, r.retry, r.outcomes_json(), r.final_T_world_obj and np.round(r.final_T_world_obj, 6).tolist())
        for r in records
    ]


def test_a_scene_is_cleared_top_most_first_and_replays_the_same(cell: SimCell) -> None:
    # two boxes lying on their faces: the iris brand down, the juno brand up and (85 mm deep) the higher one
    objects = [
        (_obj(1, "demo-iris", "down", 80.0, 30.0, 40.0), "down"),
        (_obj(2, "demo-juno", "up", -90.0, 10.0, -15.0), "up"),
    ]
    first = _scene(cell, objects, Method.active)
    assert [i for i, retry, *_ in first if not retry] == [2, 1]  # the top-most first
    juno = next(o for i, r, o, _ in first if i == 2 and not r)
    assert juno == {"first_pick": True, "second_pick": True, "place": True}
    assert _scene(cell, objects, Method.active) == first  # reseeded per scene: the same trials again


def test_the_baseline_does_not_attempt_a_brand_down_object(cell: SimCell) -> None:
    record = run_trial(
        cell,
        [_obj(1, "demo-iris", "down", 0.0, 0.0, 0.0)],
        _spec(Method.baseline, 1, "down"),
        default_cell(),
        _truth,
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
    record = run_trial(
        cell, [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)], _spec(Method.baseline, 1), default_cell(), _truth, GEOMETRY
    )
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
    record = run_trial(
        cell, [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)], _spec(Method.baseline, 1), default_cell(), _truth, GEOMETRY
    )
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
    record = run_trial(
        cell, [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)], _spec(Method.baseline, 1), default_cell(), _truth, GEOMETRY
    )
    assert timed_out
    assert record.failure is None and record.outcomes == {Stage.pick: True, Stage.place: True}


def test_an_object_that_shifts_in_the_tool_and_is_held_again_is_no_drop(cell: SimCell) -> None:
    """The drift that counts as a drop is measured from where the tool last held the object: it may turn a little
    in the fingers (a hand-over) and be held again; moving DROP_MM while nothing holds it is a drop."""
    objects = [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)]
    camera = load_scene(cell, objects, np.random.default_rng(0))
    try:
        sim = SimPlacementCell(cell, camera, _truth(camera, {1: "demo-iris"}), GEOMETRY, default_cell(), 1, "A1")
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


@pytest.mark.parametrize("checked", [True, False])
def test_the_carry_keeps_the_held_product_clear_of_the_shelf(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch, checked: bool
) -> None:
    # a lying cylinder for bin B3, from a generated benchmark's Single-1: the first carry the route planner finds
    # swings it through a shelf board, which knocks it out of the fingers, unless the product itself is kept clear
    T = np.eye(4)
    T[:3, :3] = [[0.9253, -0.3019, 0.2295], [0.2182, -0.0712, -0.9733], [0.3101, 0.9507, 0.0]]
    T[:3, :3] = np.linalg.svd(T[:3, :3])[0] @ np.linalg.svd(T[:3, :3])[2]  # the rounded rotation made orthonormal
    T[:3, 3] = (74.12, -24.16, 41.95)
    if not checked:  # the product covered by one point-sized sphere at the flange: in effect not checked
        monkeypatch.setattr("robot.sim_placement.box_spheres", lambda half, T_flange: np.array([[0.0, 0.0, 0.0, 1e-3]]))
    record = run_trial(
        cell,
        [CellObject(1, CATALOG["demo-rigel"], T)],
        TrialSpec(Method.baseline, "s", "single-1", 1, "up", "B3", 0, "truth"),
        default_cell(),
        _truth,
        GEOMETRY,
    )
    if checked:
        assert record.outcomes == {Stage.pick: True, Stage.place: True}, record.failure
    else:
        assert record.outcomes[Stage.pick] is False and "lost the object" in (record.failure or "")


@pytest.mark.parametrize("hover", [True, False])
def test_the_ur5_comes_down_to_a_pick_from_above_clear_of_the_other_totes_wall(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch, hover: bool
) -> None:
    # a generated benchmark's Duplicated-2 scene: two demo-galaxia, the top one set down brand up in the uncluttered
    # tote with its fingers to close along x; a joint move straight to the pre-grasp (100 mm over that tote's
    # floor) swept the open fingers through the cluttered tote's +x wall beside it (which splayed them past their
    # stroke: the grasp closed on nothing before the noslip pass held them)
    if not hover:
        monkeypatch.setattr("robot.place_route.HOVER_Z_MM", -1e9)
    touched: set[str] = set()

    def fingers_on_the_cluttered_tote() -> None:
        m, d = cell.model, cell.data
        for c in d.contact[: d.ncon]:
            names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in (c.geom1, c.geom2)}
            if any(n.endswith(("_pad", "_link")) for n in names) and any(n.startswith("cluttered_tote") for n in names):
                touched.update(names)

    def watched_pick(arm: RouteArm, route: Route) -> None:
        cell.watch(0.01, fingers_on_the_cluttered_tote)
        run_pick(arm, route)

    monkeypatch.setattr("robot.sim_placement.run_pick", watched_pick)
    poses = {
        1: [
            [-0.97864, -0.00023, -0.20560, -51.73],
            [0.20560, 0.00003, -0.97864, -30.32],
            [0.00023, -1.0, 0.00002, 27.45],
        ],
        2: [
            [-0.35787, -0.00083, 0.93377, 13.78],
            [-0.93377, 0.00018, -0.35787, -41.90],
            [0.00013, -1.0, -0.00083, 82.37],
        ],
    }
    objects = [CellObject(instance, CATALOG["demo-galaxia"], _pose(rows)) for instance, rows in poses.items()]
    spec = TrialSpec(Method.active, "s", "duplicated-2", 2, "up", "A1", 0, "truth")
    top = next(
        iter(run_scene(cell, objects, [spec, replace(spec, instance=1)], default_cell(), _truth, GEOMETRY, seed=0))
    )
    assert top.instance == 2 and top.outcomes[Stage.first_pick] is True
    if hover:
        assert top.outcomes == {Stage.first_pick: True, Stage.second_pick: True, Stage.place: True}, top.failure
        assert not touched
    else:
        assert {"right_pad", "cluttered_tote_1"} <= touched, touched


@pytest.mark.parametrize("avoided", [True, False])
def test_the_carry_keeps_the_product_clear_of_the_ur3_waiting_at_home(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch, avoided: bool
) -> None:
    # a generated benchmark's Multiple-2 scene: the demo-quasar, set down in the uncluttered tote and picked again,
    # is carried to bin B2; the first carry found swings it through the cup of the UR3 waiting at home, which knocks
    # it out of the fingers, unless the UR3 where it stands is among what the carry keeps clear of
    if not avoided:
        monkeypatch.setattr(SimPlacementCell, "_ur3_boxes", lambda self: [])
    rows = {
        1: [[0.7143, -0.23303, -0.65991, -110.22], [-0.62737, 0.20467, -0.75135, 8.60], [0.31015, 0.95069, 0.0, 41.95]],
        2: [[0.9896, 0.0, 0.14384, 107.83], [-0.14384, 0.0, 0.9896, 13.91], [0.0, -1.0, 0.0, 39.97]],
    }
    objects = [CellObject(i, CATALOG[slug], _pose(rows[i])) for i, slug in ((1, "demo-quasar"), (2, "demo-cometa"))]
    specs = [
        TrialSpec(Method.active, "s", "multiple-2", 1, "up", "B2", 0, "truth"),
        TrialSpec(Method.active, "s", "multiple-2", 2, "up", "A3", 0, "truth"),
    ]
    quasar = next(
        r for r in run_scene(cell, objects, specs, default_cell(), _truth, GEOMETRY, seed=0) if r.instance == 1
    )
    assert quasar.outcomes[Stage.second_pick] is avoided, quasar.failure
    if avoided:
        assert quasar.outcomes[Stage.place] is True, quasar.failure
    else:
        assert "the gripper lost the object" in (quasar.failure or "")


@pytest.mark.parametrize("noslip", [True, False])
def test_a_cylinder_pinched_across_its_diameter_stays_in_the_fingers_through_the_carry(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch, noslip: bool
) -> None:
    # a generated benchmark's Clutter-3 scene: the demo-quasar standing on its cap, set down and picked again across
    # its 84 mm diameter for bin B2; without the noslip pass the soft friction lets it creep round in the fingers
    # through the carry (2°, then 10° a second, touching nothing else) until it drops out
    if not noslip:
        monkeypatch.setattr("robot.sim_model.NOSLIP_ITERATIONS", 0)
    rows = {
        1: [
            [-0.43573, -0.48842, 0.75603, 51.26],
            [-0.5033, -0.56416, -0.65454, 46.33],
            [0.74621, -0.66571, 0.0, 35.95],
        ],
        2: [[0.7781, 0.62814, 0.00002, 125.76], [-0.62814, 0.7781, -0.00007, 100.54], [-0.00006, 0.00004, 1.0, 64.97]],
        3: [[-0.02581, 0.0, -0.99967, -98.31], [0.99967, 0.0, -0.02581, -17.62], [0.0, -1.0, 0.0, 24.97]],
    }
    slugs = {1: "demo-orbit", 2: "demo-quasar", 3: "demo-kepler"}
    objects = [CellObject(i, CATALOG[slugs[i]], _pose(rows[i])) for i in rows]
    specs = [
        TrialSpec(Method.active, "s", "clutter-3", i, facing, b, 0, "truth")
        for i, facing, b in ((1, "down", "A3"), (2, "up", "B2"), (3, "up", "B2"))
    ]
    quasar = next(iter(run_scene(cell, objects, specs, default_cell(), _truth, GEOMETRY, seed=0)))
    assert quasar.instance == 2 and quasar.outcomes[Stage.first_pick] is True
    if noslip:
        assert quasar.outcomes == {Stage.first_pick: True, Stage.second_pick: True, Stage.place: True}, quasar.failure
    else:
        assert quasar.outcomes[Stage.second_pick] is False and "the gripper lost the object" in (quasar.failure or "")


@pytest.mark.parametrize("slug", ["demo-juno", "demo-rigel"])
@pytest.mark.parametrize("remembered", [True, False])
def test_two_copies_share_a_bin_each_placed_clear_of_the_other(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch, slug: str, remembered: bool
) -> None:
    # a Duplicated-2 scene's two copies go to the same bin: the second one, carried to where the first stands, is
    # driven into it and shoves it (before the noslip pass it turned in the fingers and ended brand up or inward);
    # placed in front of it, it leaves the first where it was
    if not remembered:  # every bin empty to the planner, as before it kept what it had put where
        monkeypatch.setattr("robot.shelf_bins.BinContents.taken", lambda self, name: ())
    objects = [_obj(1, slug, "up", -90.0, 0.0, 10.0), _obj(2, slug, "up", 90.0, 0.0, -20.0)]
    specs = [_spec(Method.baseline, o.instance, "up", "A1") for o in objects]
    poses = []
    for record in run_scene(cell, objects, specs, default_cell(), _truth, GEOMETRY, seed=3, retry=False):
        assert record.outcomes == {Stage.pick: True, Stage.place: True}, record.failure
        poses.append(cell.object_poses()[1].copy())  # the first copy, after each trial
    shoved = float(np.linalg.norm(poses[1][:3, 3] - poses[0][:3, 3]))
    turned = float(np.degrees(np.arccos(np.clip((np.trace(poses[0][:3, :3].T @ poses[1][:3, :3]) - 1) / 2, -1, 1))))
    if remembered:
        assert shoved < 1.0 and turned < 1.0, (shoved, turned)
        second = cell.object_poses()[2]  # in front of the first: nearer the opening
        opening = np.asarray(default_cell().shelf.bin("A1").opening)
        assert (second[:3, 3] - poses[1][:3, 3]) @ opening > 50.0
    else:
        assert shoved > 3.0, (shoved, turned)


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
    objects = [_obj(1, slug, "up", 0.0, 0.0, 0.0)]
    camera = load_scene(cell, objects, np.random.default_rng(0))
    try:
        sim = SimPlacementCell(cell, camera, _truth(camera, {1: slug}), GEOMETRY, default_cell(), 1, "A1")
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
        cell, [_obj(1, "demo-iris", "up", 0.0, 0.0, 20.0)], _spec(Method.active, 1), default_cell(), _truth, GEOMETRY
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
        [_obj(1, "demo-equinox", "down", 0.0, 0.0, 30.0)],
        _spec(Method.active, 1, "down"),
        default_cell(),
        _truth,
        GEOMETRY,
    )
    assert any("held up cup-up for the UR5" in t.reason for t in record.transitions)
    assert len(apart_mm) == 1 and apart_mm[0] > 500.0  # the box in its bin, far from the cup, when the UR3 left
    assert record.outcomes[Stage.second_pick] is True and record.outcomes[Stage.place] is True, record.failure
