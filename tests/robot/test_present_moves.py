"""The UR3's presenting motions: candidates tried whole on a twin, the first that clears taken."""

from __future__ import annotations

import math

import numpy as np
import pytest

from capture.hardware import ArmError
from robot.place_route import RouteArm
from robot.present_moves import (
    LOWEST_CUP_MM,
    PRESENT_AT_MM,
    NoPresentation,
    Presentation,
    across_turn_yaw_deg,
    cup_down,
    first_clear,
    put_down_candidates,
    set_down_after_turn_candidates,
    set_down_tcp,
    side_view_candidates,
    turn_up_candidates,
    yaw_onto_deg,
)
from robot.sim_cell import SimCell
from robot.sim_model import SimProduct
from robot.sim_trials import suction_lift


def _lifted(cell: SimCell, xyz: tuple[float, float, float]) -> np.ndarray:
    """The UR3 moved to hold its cup straight down at ``xyz`` (world, mm), as after a suction pick's lift."""
    T = cup_down(xyz)
    cell.ur3.move_pose(cell.flange_for("suction", T))
    return cell.T_world_tcp("suction")


def test_the_first_clear_candidate_is_taken_and_nothing_moves_while_trying(sim_cell: SimCell) -> None:
    before = sim_cell.ur3.actual_joints()

    def refused(arm: RouteArm) -> None:
        raise ArmError("ur3 waypoint 3/9: link 5 would hit the cluttered_tote -y wall (2 mm into it)")

    def fine(arm: RouteArm) -> None:
        arm.line(sim_cell.T_world_tcp("suction") @ np.diag([1.0, 1.0, 1.0, 1.0]))

    chosen = first_clear(
        sim_cell.ur3,
        sim_cell.layout.T_flange_cup,
        iter([Presentation(refused, fine, "first"), Presentation(fine, fine, "second")]),
    )
    assert chosen.what == "second"
    assert np.allclose(sim_cell.ur3.actual_joints(), before)  # only twins moved


def test_no_clear_candidate_says_why(sim_cell: SimCell) -> None:
    def refused(arm: RouteArm) -> None:
        raise ArmError("link 5 would hit the cluttered_tote -y wall")

    with pytest.raises(NoPresentation, match=r"among 2 candidates: link 5 would hit the cluttered_tote -y wall"):
        first_clear(
            sim_cell.ur3,
            sim_cell.layout.T_flange_cup,
            iter([Presentation(refused, refused, "a"), Presentation(refused, refused, "b")]),
        )


@pytest.mark.parametrize("xyz", [(0.0, -60.0, 250.0), (-120.0, 80.0, 200.0), (120.0, -100.0, 220.0)])
def test_a_lifted_object_can_be_turned_cup_up_and_shown_on_its_sides(
    sim_cell: SimCell, xyz: tuple[float, float, float]
) -> None:
    T_lift = _lifted(sim_cell, xyz)
    home = np.asarray(sim_cell.layout.ur3_home_joints, np.float64)
    arm = RouteArm(sim_cell.ur3, sim_cell.layout.T_flange_cup)
    chosen = first_clear(sim_cell.ur3, sim_cell.layout.T_flange_cup, turn_up_candidates(T_lift, home))
    chosen.approach(arm)
    T_up = sim_cell.T_world_tcp("suction")
    assert np.allclose(T_up[:3, 3], PRESENT_AT_MM, atol=0.5)
    assert T_up[2, 2] > 0.999  # the cup points straight up: the object's underside faces the camera
    shown = 0
    for _, candidates in side_view_candidates(sim_cell.T_world_tcp("suction"), T_lift, home):
        try:
            view = first_clear(sim_cell.ur3, sim_cell.layout.T_flange_cup, candidates)
        except NoPresentation:
            continue
        view.approach(arm)
        assert abs(sim_cell.T_world_tcp("suction")[2, 2]) < 1e-3  # the cup horizontal: a side faces up
        shown += 1
    assert shown >= 2
    view.leave(arm)
    assert np.allclose(sim_cell.ur3.actual_joints(), home)


def test_an_object_held_turned_is_turned_back_and_set_down_in_the_uncluttered_tote(sim_cell: SimCell) -> None:
    T_lift = _lifted(sim_cell, (0.0, -60.0, 250.0))
    home = np.asarray(sim_cell.layout.ur3_home_joints, np.float64)
    arm = RouteArm(sim_cell.ur3, sim_cell.layout.T_flange_cup)
    first_clear(sim_cell.ur3, sim_cell.layout.T_flange_cup, turn_up_candidates(T_lift, home)).approach(arm)
    assert sim_cell.T_world_tcp("suction")[2, 2] > 0.999  # held cup-up
    floor = sim_cell.layout.uncluttered_tote.T_world_tote[:3, 3]
    spot = (float(floor[0]), float(floor[1]), float(floor[2]))
    chosen = first_clear(
        sim_cell.ur3,
        sim_cell.layout.T_flange_cup,
        set_down_after_turn_candidates(T_lift, [spot], 60.0, home),
    )
    assert chosen.what.startswith("turned back cup-down at (")
    chosen.approach(arm)
    T_release = sim_cell.T_world_tcp("suction")
    assert T_release[2, 2] < -0.999  # pointing down again: the object hangs as it lay
    # the cup holds nothing here: the descent until contact met nothing and went on to its lowest
    assert np.allclose(T_release[:3, 3], [spot[0], spot[1], spot[2] + LOWEST_CUP_MM], atol=0.5)
    # the heading of the lift kept: the wrist not turned about the vertical on the way
    assert np.allclose(T_release[:2, 0], T_lift[:2, 0], atol=1e-3)
    chosen.leave(arm)
    assert np.allclose(sim_cell.ur3.actual_joints(), home)


@pytest.mark.parametrize("turn_axis", ["x", "y"])
@pytest.mark.parametrize("line_deg", [0.0, 40.0, -75.0, 90.0])
def test_the_yaw_lays_a_held_line_square_across_the_turn_axis(turn_axis: str, line_deg: float) -> None:
    T = cup_down((0.0, -90.0, 380.0))
    a = np.array([np.cos(np.radians(line_deg)), np.sin(np.radians(line_deg)), 0.0])
    axis_tcp = T[:3, :3].T @ a
    yaw = across_turn_yaw_deg(T, axis_tcp, turn_axis)
    assert -90.0 <= yaw < 90.0
    c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    turned = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ a
    along = {"x": np.array([1.0, 0.0, 0.0]), "y": np.array([0.0, 1.0, 0.0])}[turn_axis]
    assert abs(float(turned @ along)) < 1e-9  # square across the axis the cup then turns about


def _turned_up_holding(cell: SimCell, seed: int, line_offset_deg: float) -> bool:
    """A lying cylinder sucked on its top line and lifted, then turned cup-up by the first clear candidate told
    the held line is the cylinder's axis turned ``line_offset_deg`` about the cup's axis: whether the cup still
    holds it there."""
    p, _ = suction_lift(cell, seed, "cylinder")
    assert p.instance in cell.held_by("suction")
    T_down = cell.T_world_tcp("suction")
    axis_world = cell.object_poses()[p.instance][:3, 2]  # the cylinder's height runs along its z
    c, s = np.cos(np.radians(line_offset_deg)), np.sin(np.radians(line_offset_deg))
    axis_tcp = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ (T_down[:3, :3].T @ axis_world)
    home = np.asarray(cell.layout.ur3_home_joints, np.float64)
    chosen = first_clear(cell.ur3, cell.layout.T_flange_cup, turn_up_candidates(T_down, home, hold_axis_tcp=axis_tcp))
    assert "across" in chosen.what
    chosen.approach(RouteArm(cell.ur3, cell.layout.T_flange_cup))
    cell.wait(0.5)
    held = p.instance in cell.held_by("suction")
    cell.suction.vacuum_off()
    return held


def test_a_lying_cylinder_turned_cup_up_across_its_held_line_stays_on_the_cup(sim_cell: SimCell) -> None:
    # told the line a quarter turn off, the cup would turn about the cylinder's own axis, the way it rolls off the
    # lip; with the noslip pass (robot.sim_model.NOSLIP_ITERATIONS) the simulated cup holds it even so, and the
    # across turn is kept as the one a real lip peels least on
    across = [_turned_up_holding(sim_cell, seed, 0.0) for seed in (0, 1, 2, 3)]
    assert all(across), across


def _set_down(
    cell: SimCell, T_lift: np.ndarray, above_floor_mm: float, turn_deg: float = 0.0
) -> tuple[Presentation, tuple[float, float, float]]:
    """The held object set down on the uncluttered tote's centre (the first clear candidate's approach made), the
    cup ``above_floor_mm`` above the floor as expected and turned ``turn_deg`` about the vertical."""
    floor = cell.layout.uncluttered_tote.T_world_tote[:3, 3]
    spot = (float(floor[0]), float(floor[1]), float(floor[2]))
    home = np.asarray(cell.layout.ur3_home_joints, np.float64)
    chosen = first_clear(
        cell.ur3,
        cell.layout.T_flange_cup,
        put_down_candidates(T_lift, [spot], above_floor_mm, home, turns_deg=[turn_deg]),
    )
    chosen.approach(RouteArm(cell.ur3, cell.layout.T_flange_cup))
    return chosen, spot


@pytest.mark.parametrize("expected_above_mm", [0.0, 60.0])
def test_a_set_down_descends_until_the_object_meets_the_floor(sim_cell: SimCell, expected_above_mm: float) -> None:
    # an upright box taken by its top face; told it stood on the floor (0) or on something 60 mm high: either way
    # the cup stops where the box touches the floor, not at the height it was taken from
    p, _ = suction_lift(sim_cell, 0, "face")
    height = p.size_mm["height"]
    _, spot = _set_down(sim_cell, sim_cell.T_world_tcp("suction"), height + expected_above_mm)
    bottom = sim_cell.object_poses()[p.instance][2, 3] - height / 2 - spot[2]
    assert p.instance in sim_cell.held_by("suction")  # still on the cup: set down, not dropped
    assert abs(bottom) < 3.0, bottom  # resting on the floor
    assert sim_cell.T_world_tcp("suction")[2, 3] - spot[2] > LOWEST_CUP_MM + 10.0  # stopped by the touch
    sim_cell.suction.vacuum_off()


def _set_down_flat_box(cell: SimCell, along: bool) -> tuple[float, float, float]:
    """A lying 175 × 120 × 55 mm box (a brand face as large) turned 45° in the cluttered tote, taken on its top
    face's centre, set down in the 200 × 300 mm uncluttered tote told its long side (``along``) or not. Returns how
    far above the floor the cup let it go (its underside, mm), its top face's normal's z after it settled and how
    nearly its long side lay along world y when let go (|cos|)."""
    size = {"width": 175.0, "depth": 120.0, "height": 55.0}
    c = s = math.sqrt(0.5)
    T_obj = np.eye(4)
    T_obj[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T_obj[:3, 3] = (0.0, 0.0, size["height"] / 2)
    cell.reset([SimProduct(1, "flat-box", "box", size, T_obj)])
    top = cup_down((0.0, 0.0, size["height"]))
    above = top.copy()
    above[2, 3] += 150.0
    cell.ur3.move_pose(cell.flange_for("suction", above))
    cell.suction.vacuum_on()
    cell.ur3.move_linear(cell.flange_for("suction", top @ _down(3.0)))
    cell.wait(0.1)
    cell.ur3.move_linear(cell.flange_for("suction", above))
    T_lift = cell.T_world_tcp("suction")
    # the box's long side (its x) in the cup's frame, turned onto the tote's long side (world y)
    long_tcp = T_lift[:3, :3].T @ cell.object_poses()[1][:3, 0]
    turn = yaw_onto_deg(set_down_tcp(T_lift, (0.0, 0.0, 0.0), 0.0), long_tcp, (0.0, 1.0))
    chosen, spot = _set_down(cell, T_lift, size["height"], turn if along else 0.0)
    T_obj = cell.object_poses()[1]
    released = float(T_obj[2, 3]) - size["height"] / 2 - spot[2]
    along_y = abs(float(T_obj[1, 0]))  # how nearly its long side (its x) lies along the tote's long side
    cell.suction.vacuum_off()
    cell.wait(0.5)
    chosen.leave(RouteArm(cell.ur3, cell.layout.T_flange_cup))
    cell.wait(0.5)
    return released, float(cell.object_poses()[1][2, 2]), along_y


def _down(mm: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = mm  # along the cup's axis: into the face
    return T


def test_a_long_object_is_set_down_along_the_totes_long_side(sim_cell: SimCell) -> None:
    released, top_up, along_y = _set_down_flat_box(sim_cell, along=True)
    assert abs(released) < 5.0, released  # met the floor
    assert top_up > 0.98, top_up  # the face the cup held (the brand face, seen facing up) still up
    assert along_y > 0.99, along_y  # turned the right way: along the tote's long side, not across it
    # as the cup held it, the box spans 209 mm across the tote's 200: it meets the rim and is let go up there
    released, _, _ = _set_down_flat_box(sim_cell, along=False)
    assert released > 60.0, released
