"""The held face's long side, from the view a suction pick was planned in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robot.footprint import long_axis
from robot.suction_points import SuctionParams, suction_points
from synth.poses import resting_pose
from tests.robot.test_perception import INTR, Thing, camera_above, render

CAMERAS = [camera_above(), camera_above(60.0, -40.0, 620.0, tilt_deg=12.0)]


def _turn(yaw_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(min(1.0, abs(float(a @ b)))))  # as lines: either way along


@pytest.mark.parametrize("camera", CAMERAS)
@pytest.mark.parametrize("yaw_deg", [0.0, 43.0, -70.0])
def test_the_long_side_of_a_lying_box_top_is_its_width(camera: np.ndarray, yaw_deg: float) -> None:
    size = {"width": 175.0, "depth": 120.0, "height": 55.0}  # a lying box: its 175 mm side is its x
    box = Thing("box", size, resting_pose("box", size, _turn(yaw_deg), 20.0, -10.0))
    scene = render([box], camera)
    mask = scene.instance == 1
    point = suction_points(scene.depth_mm, INTR, mask, camera)[0]
    axis = long_axis(scene.depth_mm, INTR, mask, camera, point.T_world_point[:3, 3], point.normal)
    assert axis is not None
    assert _angle_deg(axis, box.T_world_obj[:3, 0]) <= 4.0
    assert abs(float(axis @ point.normal)) < 1e-9  # in the face's plane


def test_a_square_face_has_no_long_side_and_a_lying_cylinder_is_long_along_its_axis() -> None:
    camera = CAMERAS[1]
    square = {"width": 100.0, "depth": 100.0, "height": 60.0}
    box = Thing("box", square, resting_pose("box", square, _turn(30.0), 0.0, 0.0))
    scene = render([box], camera)
    mask = scene.instance == 1
    point = suction_points(scene.depth_mm, INTR, mask, camera)[0]
    assert long_axis(scene.depth_mm, INTR, mask, camera, point.T_world_point[:3, 3], point.normal) is None

    size = {"radius": 42.0, "height": 130.0}
    lying = _turn(25.0) @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    cylinder = Thing("cylinder", size, resting_pose("cylinder", size, lying, -40.0, 10.0))
    scene = render([cylinder], camera)
    mask = scene.instance == 1
    point = suction_points(scene.depth_mm, INTR, mask, camera, SuctionParams(max_tilt_deg=40.0))[0]
    axis = long_axis(scene.depth_mm, INTR, mask, camera, point.T_world_point[:3, 3], point.normal)
    assert axis is not None
    assert _angle_deg(axis, cylinder.T_world_obj[:3, 2]) <= 5.0  # a cylinder's height runs along its z


def test_bad_input_names_the_field() -> None:
    camera = CAMERAS[0]
    depth = np.zeros((INTR.height, INTR.width), np.uint16)
    with pytest.raises(ValueError, match="mask: shape"):
        long_axis(depth, INTR, np.zeros((3, 3), bool), camera, np.zeros(3), np.array([0.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="T_world_cam"):
        long_axis(depth, INTR, depth > 0, np.eye(3), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    # nothing seen: no long side rather than a guess
    assert long_axis(depth, INTR, depth > 0, camera, np.zeros(3), np.array([0.0, 0.0, 1.0])) is None
