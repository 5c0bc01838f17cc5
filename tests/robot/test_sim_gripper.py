"""The simulated Robotiq 2F-140 (and the 2F-85 a cell file may choose): top-down picks of single upright boxes and
cylinders, the Robotiq "object detected" state from stalled fingers, force and speed from the command, a held product
lost when pushed out."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from robot.hardware import Gripper, GripperError
from robot.robotiq import ROBOTIQ_2F_85, ROBOTIQ_2F_140
from robot.sim_cell import SimCell
from robot.sim_model import SimCellLayout, SimProduct
from robot.sim_trials import GRIPPABLE_BOXES, GRIPPABLE_CYLINDERS, HOLD_S, LIFT_MM, grippable, two_finger_trial
from synth.products import SPECS

log = logging.getLogger(__name__)
TRIES = 20


@pytest.mark.parametrize("shape", ["box", "cylinder"])
def test_top_down_picks_of_an_upright_product_succeed(sim_cell: SimCell, shape: str) -> None:
    results = [two_finger_trial(sim_cell, seed, shape) for seed in range(TRIES)]
    wins = [r for r in results if r.success]
    log.info("two-finger %s: %d/%d", shape, len(wins), TRIES)
    assert len(wins) >= 0.95 * TRIES, [r for r in results if not r.success]
    # success is what physics did: lifted the full 100 mm and still between the pads after the hold
    assert all(r.lifted_mm >= 0.9 * LIFT_MM for r in wins)
    assert all(r.tool_says_held for r in wins)
    assert len({r.slug for r in results}) > 1


def test_the_2f_140_takes_every_demo_product_across_the_2f_85_only_the_narrow_ones() -> None:
    assert SimCellLayout().gripper is ROBOTIQ_2F_140
    assert len(GRIPPABLE_BOXES) + len(GRIPPABLE_CYLINDERS) == len(SPECS)  # all 20, with the 10 mm margin
    narrow = grippable("box", ROBOTIQ_2F_85.stroke_mm) + grippable("cylinder", ROBOTIQ_2F_85.stroke_mm)
    assert 0 < len(narrow) < len(SPECS)
    assert all(s.get("depth", 2 * s.get("radius", 0.0)) <= 75.0 for _, s in narrow)


def _box_cell(cell: SimCell) -> tuple[SimProduct, np.ndarray]:
    slug, size = GRIPPABLE_BOXES[0]
    T = np.eye(4)
    T[:3, 3] = (20.0, -10.0, size["height"] / 2)
    p = SimProduct(1, slug, "box", size, T)
    cell.reset([p])
    grasp = np.eye(4)
    grasp[:3, :3] = np.diag([1.0, -1.0, -1.0])  # tool z down, closing along the box's y (its narrow side)
    grasp[:3, 3] = cell.object_poses()[1][:3, 3]
    return p, grasp


def test_closing_on_nothing_reports_no_object_and_closes_fully(sim_cell: SimCell) -> None:
    sim_cell.reset([])
    g = sim_cell.gripper
    assert isinstance(g, Gripper)
    g.activate()
    g.open()
    assert g.opening_mm == pytest.approx(140.0, abs=0.5)
    assert not g.object_detected
    t0 = sim_cell.time_s
    assert g.close(speed=1.0) is False
    assert g.opening_mm < 1.0 and not g.object_detected
    # 140 mm at 250 mm/s: time passed in the simulation while the fingers moved
    assert sim_cell.time_s - t0 >= 140.0 / 250.0 * 0.9
    t0 = sim_cell.time_s
    g.open(speed=0.0)  # the slowest, 30 mm/s
    assert sim_cell.time_s - t0 >= 140.0 / 30.0 * 0.9 and g.opening_mm == pytest.approx(140.0, abs=0.5)


def test_closing_on_a_box_stalls_at_its_width_and_reports_it(sim_cell: SimCell) -> None:
    p, grasp = _box_cell(sim_cell)
    g = sim_cell.gripper
    g.activate()
    g.open()
    above = grasp.copy()
    above[2, 3] += 100.0
    sim_cell.ur5.move_pose(sim_cell.flange_for("gripper", above))
    sim_cell.ur5.move_linear(sim_cell.flange_for("gripper", grasp))
    assert g.close(speed=0.5, force=0.2) is True
    assert g.object_detected
    assert g.opening_mm == pytest.approx(p.size_mm["depth"], abs=4.0)
    # the force command sets the force limit: 10 N + 0.2 × (125 − 10) N
    act = sim_cell.model.actuator("fingers").id
    assert sim_cell.model.actuator_forcerange[act, 1] == pytest.approx(33.0)
    assert p.instance in sim_cell.held_by("gripper")
    g.open()
    assert not g.object_detected and g.opening_mm > 135.0
    assert sim_cell.held_by("gripper") == frozenset()


def test_a_held_box_pushed_out_of_the_fingers_falls_and_the_fingers_close_on(sim_cell: SimCell) -> None:
    p, grasp = _box_cell(sim_cell)
    g = sim_cell.gripper
    g.activate()
    g.open()
    up = grasp.copy()
    up[2, 3] += LIFT_MM
    sim_cell.ur5.move_pose(sim_cell.flange_for("gripper", up))
    sim_cell.ur5.move_linear(sim_cell.flange_for("gripper", grasp))
    assert g.close(force=0.0)  # the weakest grip, 10 N
    sim_cell.ur5.move_linear(sim_cell.flange_for("gripper", up))
    z_held = sim_cell.object_poses()[1][2, 3]
    assert z_held > grasp[2, 3] + 0.9 * LIFT_MM and g.object_detected
    sim_cell.push(p.instance, (0.0, 0.0, -60.0))  # far beyond what 2 × 10 N of friction holds
    sim_cell.wait(HOLD_S / 2)
    sim_cell.push(p.instance, (0.0, 0.0, 0.0))
    sim_cell.wait(HOLD_S / 2)
    assert sim_cell.object_poses()[1][2, 3] < p.size_mm["height"] / 2 + 5.0  # back on the floor
    assert not g.object_detected and g.opening_mm < 1.0


def test_commands_are_checked(sim_cell: SimCell) -> None:
    sim_cell.reset([])
    fresh = type(sim_cell.gripper)(sim_cell)
    with pytest.raises(GripperError, match="not activated"):
        fresh.close()
    sim_cell.gripper.activate()
    with pytest.raises(GripperError, match="speed"):
        sim_cell.gripper.close(speed=1.5)
    with pytest.raises(GripperError, match="force"):
        sim_cell.gripper.open(force=float("nan"))


def test_a_cell_with_a_2f_85_simulates_the_85_mm_gripper() -> None:
    from robot.sim_cell import SimCell

    cell = SimCell(SimCellLayout(gripper=ROBOTIQ_2F_85), rng=np.random.default_rng(0), settle_s=0.0)
    g = cell.gripper
    assert g.model is ROBOTIQ_2F_85
    assert g.opening_mm == pytest.approx(85.0, abs=0.5)  # standing fully open from the start
    g.activate()
    t0 = cell.time_s
    assert g.close(speed=1.0, force=0.2) is False and g.opening_mm < 1.0
    assert cell.time_s - t0 >= 85.0 / 150.0 * 0.9
    act = cell.model.actuator("fingers").id
    assert cell.model.actuator_forcerange[act, 1] == pytest.approx(63.0)  # 20 N + 0.2 × (235 − 20) N
    g.open()
    assert g.opening_mm == pytest.approx(85.0, abs=0.5)
