"""The simulated suction cup: a seal sampled on the lip circle, so face centres hold and edges and curved walls
leak (the paper's Fig. 7); the filtered "well attached" signal follows what the cup really holds."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from robot.hardware import Suction
from robot.sim_cell import SimCell
from robot.sim_model import SimProduct
from robot.sim_trials import LIFT_MM, suction_trial
from robot.suction_signal import SuctionThresholds

log = logging.getLogger(__name__)
TRIES = 20
BOX = {"width": 150.0, "depth": 60.0, "height": 95.0}


def _rate(cell: SimCell, where: str) -> float:
    results = [suction_trial(cell, seed, where) for seed in range(TRIES)]
    return sum(r.success for r in results) / TRIES


def test_face_centres_hold_and_edges_and_cylinder_walls_fail_more_often(sim_cell: SimCell) -> None:
    face, edge, wall = (_rate(sim_cell, where) for where in ("face", "edge", "cylinder"))
    rates = f"suction success: face centre {face:.0%}, 5 mm from an edge {edge:.0%}, cylinder wall {wall:.0%}"
    log.info(rates)
    assert face >= 0.95, rates
    assert edge < face and wall < face, rates


def _cup_on(cell: SimCell, T_obj: np.ndarray, offset_mm: tuple[float, float], height_mm: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = T_obj[:3, 3] + T_obj[:3, :3] @ np.array([*offset_mm, 0.0]) + np.array([0.0, 0.0, height_mm])
    return T


def _up(mm: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = -mm  # the cup's z points down
    return T


def _box(cell: SimCell) -> SimProduct:
    T = np.eye(4)
    T[:3, 3] = (10.0, 20.0, BOX["height"] / 2)
    p = SimProduct(1, "aurora", "box", BOX, T)
    cell.reset([p])
    return p


def test_the_seal_is_the_lip_fraction_on_the_surface(sim_cell: SimCell) -> None:
    _box(sim_cell)
    T_obj = sim_cell.object_poses()[1]
    s = sim_cell.suction
    sim_cell.ur3.move_pose(sim_cell.flange_for("suction", _cup_on(sim_cell, T_obj, (0.0, 0.0), 150.0)))
    for offset, expected in (((0.0, 0.0), 1.0), ((0.0, 25.0), 0.55), ((40.0, 0.0), 1.0)):
        cup = _cup_on(sim_cell, T_obj, offset, BOX["height"] / 2 + 0.5)
        sim_cell.ur3.move_path([sim_cell.flange_for("suction", T) for T in (cup @ _up(20.0), cup)])
        seal, geom = s.seal()
        assert geom == sim_cell.model.geom("obj1").id
        # 5 mm from the edge a 15 mm lip overhangs where cos θ > 1/3: 39 % of the circle
        assert seal == pytest.approx(expected, abs=0.08), (offset, seal)
    above = _cup_on(sim_cell, T_obj, (0.0, 0.0), BOX["height"] / 2 + 30.0)
    sim_cell.ur3.move_linear(sim_cell.flange_for("suction", above))
    assert s.seal() == (0.0, -1)  # nothing within reach of the lip


def test_well_attached_while_held_and_not_after_a_drop_mid_lift(sim_cell: SimCell) -> None:
    p = _box(sim_cell)
    s = sim_cell.suction
    assert isinstance(s, Suction)
    T_obj = sim_cell.object_poses()[1]
    cup = _cup_on(sim_cell, T_obj, (0.0, 0.0), BOX["height"] / 2)
    above, pressed = cup.copy(), cup.copy()
    above[2, 3] += LIFT_MM
    pressed[2, 3] -= 3.0
    sim_cell.ur3.move_pose(sim_cell.flange_for("suction", above))
    assert not s.something_on_tip and not s.well_attached
    s.vacuum_on()
    assert not s.well_attached  # the grace window: nothing is said right after switching on
    sim_cell.ur3.move_linear(sim_cell.flange_for("suction", pressed))
    sim_cell.wait(0.3)
    assert s.something_on_tip and s.well_attached
    half = cup.copy()
    half[2, 3] += LIFT_MM / 2
    sim_cell.ur3.move_linear(sim_cell.flange_for("suction", half))
    assert s.well_attached and p.instance in sim_cell.held_by("suction")
    z_lifted = sim_cell.object_poses()[1][2, 3]
    assert z_lifted > T_obj[2, 3] + 0.45 * LIFT_MM
    # torn off mid-lift: far more than the cup's 40 N at full vacuum
    sim_cell.push(p.instance, (0.0, 0.0, -80.0))
    sim_cell.wait(0.05)
    sim_cell.push(p.instance, (0.0, 0.0, 0.0))
    sim_cell.ur3.move_linear(sim_cell.flange_for("suction", above))
    sim_cell.wait(0.3)
    assert sim_cell.object_poses()[1][2, 3] < BOX["height"] / 2 + 5.0  # it fell back into the tote
    assert not s.well_attached and not s.something_on_tip
    assert sim_cell.held_by("suction") == frozenset()
    s.vacuum_off()


def test_vacuum_off_releases_the_product_and_thresholds_are_per_product(sim_cell: SimCell) -> None:
    # a clipped noisy reading of a full vacuum averages about 0.992 (σ 0.02): 0.999 is out of its reach
    porous = SuctionThresholds(on_tip=0.2, attached=0.999)
    cell = SimCell(rng=np.random.default_rng(1), suction_thresholds={"aurora": porous})
    p = _box(cell)
    s = cell.suction
    T_obj = cell.object_poses()[1]
    cup = _cup_on(cell, T_obj, (0.0, 0.0), BOX["height"] / 2)
    above, pressed = cup.copy(), cup.copy()
    above[2, 3] += LIFT_MM
    pressed[2, 3] -= 3.0
    cell.ur3.move_pose(cell.flange_for("suction", above))
    s.expect("aurora")
    s.vacuum_on()
    cell.ur3.move_linear(cell.flange_for("suction", pressed))
    cell.ur3.move_linear(cell.flange_for("suction", above))
    cell.wait(0.3)
    # held, but this product's threshold asks more than the noisy reading gives: on the tip, not "well attached"
    assert p.instance in cell.held_by("suction")
    assert s.something_on_tip and not s.well_attached
    s.expect(None)
    cell.wait(0.01)
    assert s.well_attached
    s.vacuum_off()
    cell.wait(0.5)
    assert cell.object_poses()[1][2, 3] < BOX["height"] / 2 + 5.0
    assert not s.something_on_tip and not s.well_attached and s.level < 0.05
