"""The arms' links against the cell's boxes: a capsule touching a box by a millimetre is caught, one a few
millimetres clear is not, and a planned path through a tote wall is refused before anything moves."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest
from numpy.typing import NDArray

from capture import kinematics as K
from capture.hardware import ArmError
from robot.arms import SimPathArm, fk_batch
from robot.cell_boxes import CellBox, link_radii_mm, static_boxes
from robot.link_clearance import PAYLOAD_LINK, SPHERE_CELL_MM, LinkClearance, arm_boxes, box_spheres
from robot.sim_layout import SimCellLayout
from robot.sim_model import build_mjcf

Q = np.radians([30.0, -70.0, 80.0, -100.0, -90.0, 0.0])


def _slab_beside_link(link: int, gap_mm: float) -> CellBox:
    """A 100 × 100 × 10 mm slab whose face is ``gap_mm`` from the capsule of UR5 link ``link`` at ``Q``, beside the
    link's middle, facing it across the arm's plane (along joint 2's axis, away from the wrist's offset)."""
    frames = fk_batch(Q, K.UR5)[0]
    origins = np.concatenate([np.zeros((1, 3)), frames[:, :3, 3]])
    middle = (origins[link - 1] + origins[link]) / 2
    normal = -frames[1, :3, 2]  # joint 3's axis, pointing away from where d4 puts the wrist
    T = np.eye(4)
    T[:3, :3] = _frame_with_z(normal)
    T[:3, 3] = middle + normal * (link_radii_mm(K.UR5)[link - 1] + gap_mm + 5.0)
    return CellBox("slab", (50.0, 50.0, 5.0), T)


def _frame_with_z(z: NDArray[np.float64]) -> NDArray[np.float64]:
    x = np.cross(z, [1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


@pytest.mark.parametrize("link", [2, 3])
def test_a_link_a_millimetre_into_a_box_is_caught_and_one_3_mm_clear_is_not(link: int) -> None:
    frames = fk_batch(np.stack([Q, Q]), K.UR5)
    touching = LinkClearance(K.UR5, np.eye(4), [_slab_beside_link(link, -1.0)]).first_hit(frames)
    assert touching is not None
    assert (touching.waypoint, touching.link, touching.box) == (0, link, "slab")
    assert 1.0 <= touching.depth_mm < 3.0  # a millimetre, plus at most the spheres' scallop
    assert LinkClearance(K.UR5, np.eye(4), [_slab_beside_link(link, 3.0)]).first_hit(frames) is None
    # the margin asks for more room than touching
    assert LinkClearance(K.UR5, np.eye(4), [_slab_beside_link(link, 3.0)], margin_mm=5.0).first_hit(frames)


def test_the_first_waypoint_that_touches_is_named() -> None:
    box = _slab_beside_link(3, -1.0)
    away = Q.copy()
    away[0] += 0.5  # the base turned: the forearm is far from the slab
    hit = LinkClearance(K.UR5, np.eye(4), [box]).first_hit(fk_batch(np.stack([away, away, Q, Q]), K.UR5))
    assert hit is not None and hit.waypoint == 2


def test_a_path_through_the_tote_wall_is_refused_before_anything_moves() -> None:
    lay = SimCellLayout()
    clearance = LinkClearance(K.UR5, lay.T_world_ur5_base, static_boxes(lay))
    arm = SimPathArm(K.UR5, lay.T_world_ur5_base, lay.ur5_home_joints, clearance=clearance)
    free = SimPathArm(K.UR5, lay.T_world_ur5_base, lay.ur5_home_joints)
    # the flange straight down to 80 mm above the table, just beyond the cluttered tote's +y wall (y 150..158)
    goal_world = np.eye(4)
    goal_world[:3, :3] = np.diag([1.0, -1.0, -1.0])
    goal_world[:3, 3] = (0.0, 175.0, 80.0)
    goal = np.linalg.inv(lay.T_world_ur5_base) @ goal_world
    start = arm.actual_joints()
    with pytest.raises(ArmError, match=r"^ur5 waypoint \d+/\d+: link [4-6] would hit the cluttered_tote \+y wall"):
        arm.move_linear(goal)
    np.testing.assert_array_equal(arm.actual_joints(), start)
    free.move_linear(goal)  # the same line without the boxes: only the links' clearance refused it
    np.testing.assert_allclose(K.forward_kinematics(free.actual_joints()), goal, atol=1e-6)


def test_the_cell_boxes_are_the_ones_the_simulation_draws() -> None:
    lay = SimCellLayout()
    model = mujoco.MjModel.from_xml_string(build_mjcf(lay, []))
    drawn = [
        model.geom(i)
        for i in range(model.ngeom)
        if model.geom(i).name == "table"
        or model.geom(i).name.startswith(("cluttered_tote_", "uncluttered_tote_", "shelf_"))
    ]
    boxes = static_boxes(lay)
    assert len(boxes) == len(drawn) == 1 + 5 + 5 + 1 + 3 + 4  # the table, two totes; the shelf's back, floors, sides
    for box, geom in zip(boxes, drawn, strict=True):
        np.testing.assert_allclose(1000.0 * geom.pos, box.T_world_box[:3, 3], atol=1e-6)
        np.testing.assert_allclose(1000.0 * geom.size, box.half_mm, atol=1e-6)


def test_bad_clearance_settings_name_the_field() -> None:
    with pytest.raises(ValueError, match="radii_mm"):
        LinkClearance(K.UR5, np.eye(4), [], radii_mm=[10.0] * 5)
    with pytest.raises(ValueError, match="margin_mm"):
        LinkClearance(K.UR5, np.eye(4), [], margin_mm=-1.0)
    with pytest.raises(ValueError, match="clearance: made for the ur5, not the ur3"):
        SimPathArm(K.UR3, np.eye(4), [0.0, -1.5, 1.5, -1.5, -1.5, 0.0], clearance=LinkClearance(K.UR5, np.eye(4), []))


def test_frames_and_boxes_that_are_not_numbers_are_refused_not_called_clear() -> None:
    clearance = LinkClearance(K.UR5, np.eye(4), [])
    frames = fk_batch(np.stack([Q, Q]), K.UR5)
    frames[1, 2, 0, 3] = np.nan
    with pytest.raises(ValueError, match="frames: NaN"):
        clearance.first_hit(frames)
    with pytest.raises(ValueError, match=r"frames: expected \(N, 6, 4, 4\)"):
        clearance.first_hit(frames[:, :5])
    with pytest.raises(ValueError, match="T_world_base"):
        LinkClearance(K.UR5, np.full((4, 4), np.nan), [])
    with pytest.raises(ValueError, match="radii_mm"):
        LinkClearance(K.UR5, np.eye(4), [], radii_mm=[np.inf] * 6)
    with pytest.raises(ValueError, match="margin_mm"):
        LinkClearance(K.UR5, np.eye(4), [], margin_mm=np.inf)
    with pytest.raises(ValueError, match="slab: half_mm"):
        CellBox("slab", (-1.0, 10.0, 10.0), np.eye(4))
    with pytest.raises(ValueError, match="slab: T_world_box"):
        CellBox("slab", (1.0, 10.0, 10.0), np.full((4, 4), np.nan))


def test_the_spheres_round_a_box_cover_it_and_reach_little_past_its_faces() -> None:
    half = (87.5, 27.5, 60.0)
    T = np.eye(4)
    T[:3, :3] = _frame_with_z(np.array([0.0, 0.6, 0.8]))
    T[:3, 3] = (10.0, -20.0, 230.0)
    spheres = box_spheres(half, T)
    rng = np.random.default_rng(0)
    # points on the box's faces, its own frame: nothing can reach inside without passing one of them
    faces = rng.uniform(-1.0, 1.0, (4000, 3))
    side = rng.integers(0, 3, 4000)
    faces[np.arange(4000), side] = np.sign(faces[np.arange(4000), side])
    world = (faces * half) @ T[:3, :3].T + T[:3, 3]
    gaps = np.linalg.norm(world[:, None, :] - spheres[None, :, :3], axis=2) - spheres[None, :, 3]
    assert np.all(gaps.min(axis=1) <= 1e-9)  # every point in some sphere
    local = (spheres[:, :3] - T[:3, 3]) @ T[:3, :3]
    past = np.max(np.abs(local) + spheres[:, 3:] - np.asarray(half))
    assert past <= SPHERE_CELL_MM * (np.sqrt(3.0) / 2 - 0.25) + 1e-9, past
    with pytest.raises(ValueError, match="half_mm"):
        box_spheres((10.0, 0.0, 5.0), T)


def test_a_held_product_is_checked_as_a_seventh_link() -> None:
    frames = fk_batch(np.stack([Q, Q]), K.UR5)
    flange = frames[0, 5]
    # a slab 60 mm beyond the flange along its axis: clear of every link, in the way of a product held there
    T = np.eye(4)
    T[:3, :3] = flange[:3, :3]
    T[:3, 3] = flange[:3, 3] + flange[:3, 2] * 260.0
    slab = CellBox("slab", (50.0, 50.0, 5.0), T)
    clearance = LinkClearance(K.UR5, np.eye(4), [slab])
    assert clearance.first_hit(frames) is None
    held = np.eye(4)
    held[2, 3] = 195.0  # a 100 mm cube 145..245 mm beyond the flange: 10 mm short of the slab's near face
    short = clearance.carrying(box_spheres((50.0, 50.0, 50.0), held))
    assert short.first_hit(frames) is None
    held[2, 3] = 215.0  # 10 mm into the slab
    hit = clearance.carrying(box_spheres((50.0, 50.0, 50.0), held)).first_hit(frames)
    assert hit is not None and hit.link == PAYLOAD_LINK and hit.box == "slab"
    assert hit.what().startswith("the held product would hit the slab")
    assert clearance.first_hit(frames) is None  # the arm alone still clear: carrying made a copy
    with pytest.raises(ValueError, match="spheres_flange"):
        clearance.carrying(np.zeros((3, 3)))


def test_the_other_arm_is_boxes_round_its_links_and_tool_and_is_checked_among_the_cells() -> None:
    T_base = np.eye(4)
    T_base[:3, 3] = (100.0, -300.0, 50.0)
    boxes = arm_boxes("UR3", K.UR3, T_base, Q, (120.0, 15.0))
    assert [b.name for b in boxes] == [f"UR3 link {i}" for i in range(1, 7)] + ["UR3 tool"]
    frames = T_base @ fk_batch(Q, K.UR3)[0]
    origins = np.concatenate([T_base[None, :3, 3], frames[:, :3, 3]])
    tip = frames[5, :3, 3] + frames[5, :3, 2] * 120.0
    ends = [*itertools.pairwise(origins), (origins[-1], tip)]
    radii = [*link_radii_mm(K.UR3), 15.0]
    for box, (a, b), r in zip(boxes, ends, radii, strict=True):
        # each segment's ends lie inside its box, r in from its end faces, and the box is no wider than 2 r
        for end in (a, b):
            local = np.linalg.inv(box.T_world_box) @ np.append(end, 1.0)
            assert np.all(np.abs(local[:3]) <= np.asarray(box.half_mm) + 1e-6)
            assert abs(local[2]) == pytest.approx(box.half_mm[2] - r, abs=1e-6)
        assert box.half_mm[:2] == (r, r)
    # the UR5 with its tool at the UR3's cup: clear of the cell alone, not among the UR3's boxes
    cup = np.eye(4)
    cup[:3, 3] = tip
    clearance = LinkClearance(K.UR5, np.eye(4), [])
    held = clearance.carrying(box_spheres((20.0, 20.0, 20.0), np.linalg.inv(fk_batch(Q, K.UR5)[0][5]) @ cup))
    assert held.first_hit(fk_batch(Q, K.UR5)) is None
    hit = held.among(boxes).first_hit(fk_batch(Q, K.UR5))
    assert hit is not None and hit.link == PAYLOAD_LINK and hit.box == "UR3 tool"
    assert held.first_hit(fk_batch(Q, K.UR5)) is None  # among made a copy
