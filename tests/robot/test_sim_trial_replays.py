"""Placement trials replayed from scenes of a generated benchmark where a trial once failed, each with its
counterfactual (the fix switched off, the failure back): the carry clear of the shelf and of the waiting UR3, the
pick from above clear of the other tote's wall, no creep in the grip, copies sharing a bin placed clear of each
other."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np
import pytest

from robot import present_moves
from robot.cell_scene import CellObject
from robot.cell_spec import default_cell
from robot.place_route import Route, RouteArm, run_pick
from robot.present_moves import Presentation
from robot.sim_cell import SimCell
from robot.sim_placement import SimPlacementCell
from robot.sim_trial_run import TrialSpec, run_scene, run_trial
from robot.trial_record import Method, Stage
from tests.robot.trial_scenes import CATALOG, GEOMETRY, clutter_spec, resting_object, stored_pose, truth_perceiver


@pytest.fixture(scope="module")
def cell() -> SimCell:
    return SimCell()


@pytest.fixture(scope="module")
def cell_2ms() -> SimCell:
    """The cell stepped every 2 ms, as when these scenes were found failing (the trials step every 4 ms): two of
    the counterfactuals below fail at that step only, the scenes' physics being a chaotic function of it."""
    return SimCell(timestep_s=0.002)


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
        truth_perceiver,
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
    objects = [CellObject(instance, CATALOG["demo-galaxia"], stored_pose(rows)) for instance, rows in poses.items()]
    spec = TrialSpec(Method.active, "s", "duplicated-2", 2, "up", "A1", 0, "truth")
    top = next(
        iter(
            run_scene(
                cell, objects, [spec, replace(spec, instance=1)], default_cell(), truth_perceiver, GEOMETRY, seed=0
            )
        )
    )
    assert top.instance == 2 and top.outcomes[Stage.first_pick] is True
    if hover:
        assert top.outcomes == {Stage.first_pick: True, Stage.second_pick: True, Stage.place: True}, top.failure
        assert not touched
    else:
        assert {"right_pad", "cluttered_tote_1"} <= touched, touched


@pytest.mark.parametrize("avoided", [True, False])
def test_the_carry_keeps_the_product_clear_of_the_ur3_waiting_at_home(
    cell: SimCell, cell_2ms: SimCell, monkeypatch: pytest.MonkeyPatch, avoided: bool
) -> None:
    # a generated benchmark's Multiple-2 scene: the demo-quasar, set down in the uncluttered tote and picked again,
    # is carried to bin B2; the first carry found swings it through the cup of the UR3 waiting at home, which knocks
    # it out of the fingers, unless the UR3 where it stands is among what the carry keeps clear of
    if not avoided:
        monkeypatch.setattr(SimPlacementCell, "_ur3_boxes", lambda self: [])
        cell = cell_2ms
    rows = {
        1: [[0.7143, -0.23303, -0.65991, -110.22], [-0.62737, 0.20467, -0.75135, 8.60], [0.31015, 0.95069, 0.0, 41.95]],
        2: [[0.9896, 0.0, 0.14384, 107.83], [-0.14384, 0.0, 0.9896, 13.91], [0.0, -1.0, 0.0, 39.97]],
    }
    objects = [
        CellObject(i, CATALOG[slug], stored_pose(rows[i])) for i, slug in ((1, "demo-quasar"), (2, "demo-cometa"))
    ]
    specs = [
        TrialSpec(Method.active, "s", "multiple-2", 1, "up", "B2", 0, "truth"),
        TrialSpec(Method.active, "s", "multiple-2", 2, "up", "A3", 0, "truth"),
    ]
    quasar = next(
        r for r in run_scene(cell, objects, specs, default_cell(), truth_perceiver, GEOMETRY, seed=0) if r.instance == 1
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
    objects = [CellObject(i, CATALOG[slugs[i]], stored_pose(rows[i])) for i in rows]
    specs = [
        TrialSpec(Method.active, "s", "clutter-3", i, facing, b, 0, "truth")
        for i, facing, b in ((1, "down", "A3"), (2, "up", "B2"), (3, "up", "B2"))
    ]
    quasar = next(iter(run_scene(cell, objects, specs, default_cell(), truth_perceiver, GEOMETRY, seed=0)))
    assert quasar.instance == 2 and quasar.outcomes[Stage.first_pick] is True
    if noslip:
        assert quasar.outcomes == {Stage.first_pick: True, Stage.second_pick: True, Stage.place: True}, quasar.failure
    else:
        assert quasar.outcomes[Stage.second_pick] is False and "the gripper lost the object" in (quasar.failure or "")


@pytest.mark.parametrize("slug", ["demo-juno", "demo-rigel"])
@pytest.mark.parametrize("remembered", [True, False])
def test_two_copies_share_a_bin_each_placed_clear_of_the_other(
    cell: SimCell, cell_2ms: SimCell, monkeypatch: pytest.MonkeyPatch, slug: str, remembered: bool
) -> None:
    # a Duplicated-2 scene's two copies go to the same bin: the second one, carried to where the first stands, is
    # driven into it and shoves it (before the noslip pass it turned in the fingers and ended brand up or inward);
    # placed in front of it, it leaves the first where it was
    if not remembered:  # every bin empty to the planner, as before it kept what it had put where
        monkeypatch.setattr("robot.shelf_bins.BinContents.taken", lambda self, name: ())
        cell = cell_2ms
    objects = [resting_object(1, slug, "up", -90.0, 0.0, 10.0), resting_object(2, slug, "up", 90.0, 0.0, -20.0)]
    specs = [clutter_spec(Method.baseline, o.instance, "up", "A1") for o in objects]
    poses = []
    for record in run_scene(cell, objects, specs, default_cell(), truth_perceiver, GEOMETRY, seed=3, retry=False):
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


@pytest.mark.parametrize("elbow_up", [True, False])
def test_a_set_down_after_the_views_reaches_over_the_clear_tote_elbow_up(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch, elbow_up: bool
) -> None:
    # a generated benchmark's Clutter-3 object: demo-juno lying brand down, turned cup-up and its sides shown with
    # no brand name seen (the cup covers it), then to be set down for another look; from the turned presentation
    # the configuration nearest the arm's is elbow down, and its joint move over the uncluttered tote dips the
    # upper arm into the cluttered tote's near wall: every candidate refused, the object left held up unseen
    if not elbow_up:
        monkeypatch.setattr("robot.present_moves.put_down_candidates", _without_elbow_up)
    rows = [[0.9632, 0.26878, 0.0, -82.65], [-0.26878, 0.9632, 0.0, -86.29], [0.0, 0.0, 1.0, 32.47]]
    objects = [CellObject(3, CATALOG["demo-juno"], stored_pose(rows))]
    spec = TrialSpec(Method.active, "s", "clutter-3", 3, "down", "B1", 0, "truth")
    record = run_trial(cell, objects, spec, default_cell(), truth_perceiver, GEOMETRY)
    shown = next(t.reason for t in record.transitions if t.source == "present")
    assert "no side showed the brand name" in shown, shown
    if elbow_up:
        assert "elbow up in the uncluttered tote" in shown, shown
        assert record.outcomes == {Stage.first_pick: True, Stage.second_pick: True, Stage.place: True}, record.failure
    else:
        assert "in the uncluttered tote" not in shown and record.failure == "perceive: no brand name of demo-juno seen"


_PUT_DOWN_CANDIDATES = present_moves.put_down_candidates


def _without_elbow_up(*args: Any, **kwargs: Any) -> Iterator[Presentation]:
    """The set-down candidates as before the elbow-up ones: only those over the spot as the arm stands."""
    return (c for c in _PUT_DOWN_CANDIDATES(*args, **kwargs) if not c.what.endswith("elbow up"))
