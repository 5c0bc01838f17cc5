"""Suction points on ray-cast depth (whole millimetres, as the camera gives it): box tops, lying cylinders, edges."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from robot.suction_points import SuctionParams, smallest_eigenpairs, suction_points, suction_poses, surface_axis
from synth.poses import resting_pose
from tests.robot.test_perception import INTR, Thing, camera_above, render

JUNO = {"width": 125.0, "depth": 85.0, "height": 65.0}
QUASAR = {"radius": 42.0, "height": 130.0}
LYING = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # the cylinder's axis along world y


def _box(
    x: float = 30.0, y: float = -20.0, size: dict[str, float] = JUNO, R: NDArray[np.float64] | None = None
) -> Thing:
    return Thing("box", size, resting_pose("box", size, np.eye(3) if R is None else R, x, y))


def _cylinder(x: float = -40.0, y: float = 10.0) -> Thing:
    return Thing("cylinder", QUASAR, resting_pose("cylinder", QUASAR, LYING, x, y))


CAMERAS = [camera_above(), camera_above(60.0, -40.0, 620.0, tilt_deg=12.0)]


@pytest.mark.parametrize("camera", CAMERAS)
def test_the_best_point_on_a_box_top_is_near_the_face_centre(camera: NDArray[np.float64]) -> None:
    box = _box()
    scene = render([box], camera)
    points = suction_points(scene.depth_mm, INTR, scene.instance == 1, camera)
    best = points[0]
    top_centre = box.T_world_obj[:3, 3] + [0.0, 0.0, JUNO["height"] / 2]
    assert np.linalg.norm(best.T_world_point[:3, 3] - top_centre) <= 10.0
    assert best.tilt_deg <= 3.0 and best.normal[2] > 0.998
    np.testing.assert_allclose(best.T_world_point[:3, 2], best.normal)
    assert best.edge_mm >= 30.0  # the face is 85 mm across: the centre is > 40 mm from its edges
    assert [p.score for p in points] == sorted((p.score for p in points), reverse=True)
    assert scene.instance[best.px[1], best.px[0]] == 1


@pytest.mark.parametrize("camera", CAMERAS)
def test_the_best_point_on_a_lying_cylinder_is_on_its_top_line_and_less_flat_than_a_box(
    camera: NDArray[np.float64],
) -> None:
    cylinder = _cylinder()
    scene = render([cylinder], camera)
    best = suction_points(scene.depth_mm, INTR, scene.instance == 1, camera)[0]
    x, _, z = best.T_world_point[:3, 3]
    # on the top line (x = -40, z = 84) within the resolution of whole-millimetre depth at 1.7 mm per pixel
    assert abs(x - cylinder.T_world_obj[0, 3]) <= 5.0 and z == pytest.approx(2 * QUASAR["radius"], abs=1.5)
    assert best.tilt_deg <= 8.0
    box_scene = render([_box()], camera)
    box_best = suction_points(box_scene.depth_mm, INTR, box_scene.instance == 1, camera)[0]
    assert best.curvature > 1.5 * box_best.curvature
    assert best.score < box_best.score


def test_on_a_lying_cylinder_seen_from_one_side_the_cup_goes_on_the_top_line() -> None:
    # a camera 240 mm to the side sees more of one flank: the candidates' centroid lies off the top line, and with
    # the clutter's 40° tilt limit a cup there (a few degrees off level) lets the cylinder roll off it
    camera = camera_above(200.0, 0.0, 600.0)
    cylinder = _cylinder()
    scene = render([cylinder], camera)
    points = suction_points(scene.depth_mm, INTR, scene.instance == 1, camera, SuctionParams(max_tilt_deg=40.0))
    best = points[0]
    assert best.tilt_deg <= 2.5
    assert abs(best.T_world_point[0, 3] - cylinder.T_world_obj[0, 3]) <= 2.5
    assert all(p.tilt_deg <= 2.5 for p in points)  # the next ones further along the top line, not on a flank


@pytest.mark.parametrize("yaw_deg", [0.0, 35.0, -70.0])
def test_the_surface_axis_of_a_lying_cylinder_is_its_axis_and_a_box_face_has_none(yaw_deg: float) -> None:
    camera = CAMERAS[1]
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    cylinder = Thing("cylinder", QUASAR, resting_pose("cylinder", QUASAR, turn @ LYING, -40.0, 10.0))
    scene = render([cylinder], camera)
    point = suction_points(scene.depth_mm, INTR, scene.instance == 1, camera, SuctionParams(max_tilt_deg=40.0))[0]
    axis = surface_axis(scene.depth_mm, INTR, scene.instance == 1, camera, point)
    assert axis is not None
    true_axis = cylinder.T_world_obj[:3, 2]  # a cylinder's height runs along its z
    assert math.degrees(math.acos(min(1.0, abs(float(axis @ true_axis))))) <= 5.0
    box = _box(R=turn)
    box_scene = render([box], camera)
    box_point = suction_points(box_scene.depth_mm, INTR, box_scene.instance == 1, camera)[0]
    assert surface_axis(box_scene.depth_mm, INTR, box_scene.instance == 1, camera, box_point) is None


def test_points_near_edges_rank_lower() -> None:
    camera = CAMERAS[1]
    scene = render([_box()], camera)
    points = suction_points(scene.depth_mm, INTR, scene.instance == 1, camera, SuctionParams(top_k=200))
    near_edge = [p for p in points if p.edge_mm < 5.0]
    inside = [p for p in points if p.edge_mm >= 20.0]
    assert near_edge and inside
    assert max(p.score for p in near_edge) < 0.3 * points[0].score
    assert max(p.score for p in near_edge) < min(p.score for p in inside)


def test_a_depth_step_inside_one_mask_is_an_edge() -> None:
    """Two boxes side by side in one mask (the paper's Fig. 7c): the point keeps away from where they meet."""
    low, high = _box(-40.0, 0.0), _box(85.0, 0.0, {"width": 125.0, "depth": 85.0, "height": 95.0})
    camera = CAMERAS[0]
    scene = render([low, high], camera)
    points = suction_points(scene.depth_mm, INTR, scene.instance > 0, camera, SuctionParams(top_k=50))
    junction_x = 22.5  # where the two boxes meet
    for p in points[:5]:
        assert abs(p.T_world_point[0, 3] - junction_x) >= 15.0
    assert all(abs(p.T_world_point[0, 3] - junction_x) >= p.edge_mm - 1.0 for p in points)


def test_a_tilted_face_and_an_empty_mask_give_no_point() -> None:
    c, s = math.cos(math.radians(35.0)), math.sin(math.radians(35.0))
    tilted = _box(R=np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]))
    camera = CAMERAS[0]
    scene = render([tilted], camera)
    assert suction_points(scene.depth_mm, INTR, scene.instance == 1, camera) == []
    assert suction_points(scene.depth_mm, INTR, np.zeros((240, 320), bool), camera) == []
    loose = SuctionParams(max_tilt_deg=40.0)
    assert suction_points(scene.depth_mm, INTR, scene.instance == 1, camera, loose)[0].tilt_deg > 30.0


def test_suction_poses_press_into_the_surface_along_the_normal() -> None:
    camera = CAMERAS[1]
    scene = render([_box()], camera)
    best = suction_points(scene.depth_mm, INTR, scene.instance == 1, camera)[0]
    poses = suction_poses(best, pre_mm=100.0, lift_mm=150.0, press_mm=3.0)
    np.testing.assert_allclose(poses.T_world_tcp[:3, 2], -best.normal, atol=1e-12)
    np.testing.assert_allclose(poses.T_world_tcp[:3, 3], best.T_world_point[:3, 3] - 3.0 * best.normal)
    np.testing.assert_allclose(poses.T_world_pre_tcp[:3, 3], best.T_world_point[:3, 3] + 100.0 * best.normal)
    np.testing.assert_allclose(poses.T_world_lift_tcp[:3, 3] - poses.T_world_tcp[:3, 3], [0.0, 0.0, 150.0])
    assert np.linalg.det(poses.T_world_tcp[:3, :3]) == pytest.approx(1.0)


def test_a_suction_from_above_comes_straight_down_with_the_cup_along_the_normal() -> None:
    c, s = math.cos(math.radians(35.0)), math.sin(math.radians(35.0))
    tilted = _box(R=np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]))
    camera = CAMERAS[0]
    scene = render([tilted], camera)
    point = suction_points(scene.depth_mm, INTR, scene.instance == 1, camera, SuctionParams(max_tilt_deg=40.0))[0]
    along = suction_poses(point, 100.0, 150.0, 3.0)
    above = suction_poses(point, 100.0, 150.0, 3.0, from_above=True)
    np.testing.assert_allclose(above.T_world_tcp, along.T_world_tcp)  # the same pick ...
    np.testing.assert_allclose(above.T_world_pre_tcp[:3, :3], above.T_world_tcp[:3, :3])
    # ... come to from 103 mm straight above (the press included), not from out along the leaning normal
    np.testing.assert_allclose(above.T_world_pre_tcp[:3, 3] - above.T_world_tcp[:3, 3], [0.0, 0.0, 103.0], atol=1e-9)
    assert np.linalg.norm(along.T_world_pre_tcp[:2, 3] - along.T_world_tcp[:2, 3]) > 50.0


def test_closed_form_eigenpairs_agree_with_numpy() -> None:
    rng = np.random.default_rng(4)
    A = rng.normal(size=(500, 3, 3)) * np.array([30.0, 10.0, 0.1])[None, :, None]
    cov = A @ A.transpose(0, 2, 1)
    value, vector = smallest_eigenpairs(cov)
    w, v = np.linalg.eigh(cov)
    np.testing.assert_allclose(value, w[:, 0], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", vector, v[:, :, 0])), 1.0, atol=1e-6)


def test_bad_input_names_the_field() -> None:
    scene = render([_box()], CAMERAS[0])
    with pytest.raises(ValueError, match="mask"):
        suction_points(scene.depth_mm, INTR, (scene.instance == 1).astype(np.uint8), CAMERAS[0])
    with pytest.raises(ValueError, match="depth_mm"):
        suction_points(scene.depth_mm[:, :10], INTR, scene.instance == 1, CAMERAS[0])
    with pytest.raises(ValueError, match="max_tilt_deg"):
        SuctionParams(max_tilt_deg=95.0)
