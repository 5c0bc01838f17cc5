"""The simulated cell's physics options: products at rest sleep (MuJoCo's island sleeping) and wake when something
moves them, with the same outcome as when nothing sleeps; the contact reading behind ``held_by``."""

from __future__ import annotations

import numpy as np
import pytest

from robot.sim_cell import SimCell
from robot.sim_model import SimProduct
from robot.sim_trials import GRIPPABLE_BOXES

SLUG, SIZE = GRIPPABLE_BOXES[0]
H = SIZE["height"]


def _box(instance: int, x_mm: float, z_mm: float) -> SimProduct:
    T = np.eye(4)
    T[:3, 3] = (x_mm, 0.0, z_mm)
    return SimProduct(instance, SLUG, "box", SIZE, T)


def _pull_the_bottom_box_away(cell: SimCell) -> dict[int, np.ndarray]:
    """Two boxes stacked in the tote, left to rest, then the bottom one pushed out from under the top one."""
    cell.reset([_box(1, -60.0, H / 2), _box(2, -60.0, 1.5 * H + 1.0)])
    cell.wait(1.5)
    cell.push(1, (40.0, 0.0, 0.0))
    cell.wait(0.5)
    cell.push(1, (0.0, 0.0, 0.0))
    cell.wait(1.0)
    return cell.object_poses()


def test_products_at_rest_sleep_and_wake_when_what_they_rest_on_is_pushed_away() -> None:
    cell = SimCell(sleep=True)
    cell.reset([_box(1, -60.0, H / 2), _box(2, -60.0, 1.5 * H + 1.0)])
    cell.wait(1.5)
    bodies = [cell.body_of(1), cell.body_of(2)]
    assert not cell.data.body_awake[bodies].any()  # both at rest: neither is stepped
    resting = cell.object_poses()
    cell.wait(0.5)
    assert np.allclose(cell.object_poses()[2], resting[2])
    cell.push(1, (40.0, 0.0, 0.0))
    cell.step(1)
    assert cell.data.body_awake[bodies].all()  # the force wakes the bottom box, its contact the top one

    slept = _pull_the_bottom_box_away(cell)
    awake = _pull_the_bottom_box_away(SimCell(sleep=False))
    assert slept[2][2, 3] < 1.5 * H - 20.0  # the top box fell when its support went: it was not left floating
    for i in (1, 2):  # the same slide (about 60 mm) within 2 mm: friction's outcome is chaotic at this scale
        assert np.linalg.norm(slept[i][:3, 3] - awake[i][:3, 3]) < 2.0


def test_without_sleep_products_at_rest_stay_awake() -> None:
    cell = SimCell(sleep=False)
    cell.reset([_box(1, -60.0, H / 2)])
    cell.wait(1.5)
    assert cell.data.body_awake[cell.body_of(1)]


def test_held_by_reads_the_pads_and_the_cup_from_the_contact_list() -> None:
    cell = SimCell()
    cell.reset([_box(1, -60.0, H / 2)])
    assert cell.held_by("gripper") == frozenset()  # the box touches the tote, no tool
    assert cell.held_by("suction") == frozenset()
    with pytest.raises(ValueError, match="tool"):
        cell.held_by("magnet")
