"""The UR3's presenting motions: candidates tried whole on a twin, the first that clears taken."""

from __future__ import annotations

import numpy as np
import pytest

from capture.hardware import ArmError
from robot.place_route import RouteArm
from robot.present_moves import (
    PRESENT_AT_MM,
    NoPresentation,
    Presentation,
    cup_down,
    first_clear,
    set_down_after_turn_candidates,
    side_view_candidates,
    turn_up_candidates,
)
from robot.sim_cell import SimCell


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
    assert np.allclose(T_release[:3, 3], [spot[0], spot[1], spot[2] + 60.0], atol=0.5)
    # the heading of the lift kept: the wrist not turned about the vertical on the way
    assert np.allclose(T_release[:2, 0], T_lift[:2, 0], atol=1e-3)
    chosen.leave(arm)
    assert np.allclose(sim_cell.ur3.actual_joints(), home)
