"""Two-finger grasps from brand poses measured on ray-cast depth, and the place with the brand name facing out."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from robot.brand_pose import BrandPose, brand_pose
from robot.grasps import (
    PRE_GRASP_MM,
    ProductGeometry,
    TwoFingerTool,
    plan_two_finger,
    translation,
)
from synth.products import grasp_offset
from tests.robot.test_perception import (
    BOX_REGION,
    CYLINDER_REGION,
    INTR,
    Thing,
    angle_deg,
    brand_up_box,
    brand_up_cylinder,
    camera_above,
    detection_of,
    render,
    true_brand,
)

JUNO = (125.0, 85.0, 65.0)  # width, depth, height: 65 mm across the text fits either stroke
AURORA = (150.0, 60.0, 95.0)  # 95 mm across the text: fits the 2F-140, too wide for a 2F-85; 150 along it: for neither
ROBOTIQ_2F_85 = TwoFingerTool(stroke_mm=85.0, finger_width_mm=22.0)  # the cell file's other gripper model


def _measured(thing: Thing, slug: str, camera: NDArray[np.float64] | None = None) -> BrandPose:
    camera = camera_above(15.0, -10.0, 600.0, tilt_deg=6.0) if camera is None else camera
    scene = render([thing], camera)
    return brand_pose(detection_of(scene, thing, slug), scene.depth_mm, INTR, camera)


def _product(thing: Thing, slug: str, **kw: object) -> ProductGeometry:
    return ProductGeometry(slug, thing.shape, thing.size_mm, thing.region, **kw)  # type: ignore[arg-type]


def test_box_grasp_from_the_measured_brand_pose_centres_the_fingers_on_the_box() -> None:
    thing = brand_up_box(JUNO, yaw_deg=30.0, x_mm=20.0, y_mm=10.0)
    plan = plan_two_finger(_measured(thing, "demo-juno"), _product(thing, "demo-juno"))
    assert plan.ok and plan.reason is None and plan.grasp is not None
    g = plan.grasp
    # the box's centre (its depth is vertical: the grasp is half of it behind the brand name)
    assert np.linalg.norm(g.T_world_tcp[:3, 3] - thing.T_world_obj[:3, 3]) <= 3.0
    assert angle_deg(g.approach_world, np.array([0.0, 0.0, -1.0])) <= 3.0
    # the fingers close across the text's height (65 mm), not along its 125 mm reading direction
    assert g.finger_axis == "y" and g.width_mm == pytest.approx(65.0) and g.opening_mm == pytest.approx(75.0)
    assert abs(g.T_world_tcp[:3, 1] @ thing.T_world_obj[:3, 2]) >= math.cos(math.radians(3.0))  # the box's height
    np.testing.assert_allclose(g.T_world_pregrasp_tcp[:3, 3], g.T_world_tcp[:3, 3] - PRE_GRASP_MM * g.approach_world)
    np.testing.assert_allclose(g.T_world_lift_tcp[:3, 3] - g.T_world_tcp[:3, 3], [0.0, 0.0, 150.0])
    np.testing.assert_allclose(g.T_world_grasp, g.T_world_brand @ np.array(grasp_offset("box", thing.size_mm)))


def test_cylinder_grasp_closes_across_the_diameter_on_its_axis() -> None:
    thing = brand_up_cylinder(radius=36.0, height=120.0, yaw_deg=-40.0)  # ORBIT: 72 mm across
    plan = plan_two_finger(_measured(thing, "demo-orbit"), _product(thing, "demo-orbit"))
    assert plan.grasp is not None
    g = plan.grasp
    assert g.finger_axis == "x" and g.width_mm == pytest.approx(72.0) and g.opening_mm == pytest.approx(82.0)
    centre, normal, _ = true_brand(thing)  # on the axis, behind the label's centre
    assert np.linalg.norm(g.T_world_tcp[:3, 3] - (centre - 36.0 * normal)) <= 3.0
    assert abs(g.T_world_tcp[:3, 1] @ thing.T_world_obj[:3, 2]) <= math.sin(math.radians(3.0))  # across the axis
    wide = brand_up_cylinder(radius=42.0, height=130.0)  # QUASAR: 84 mm + margin fits the 2F-140, not a 2F-85
    assert plan_two_finger(_measured(wide, "demo-quasar"), _product(wide, "demo-quasar")).ok
    refused = plan_two_finger(_measured(wide, "demo-quasar"), _product(wide, "demo-quasar"), ROBOTIQ_2F_85)
    assert not refused.ok and refused.reason is not None and "94 mm" in refused.reason


def test_a_grasp_wider_than_the_stroke_is_refused_with_the_reason() -> None:
    thing = brand_up_box(AURORA)
    plan = plan_two_finger(_measured(thing, "demo-aurora"), _product(thing, "demo-aurora"), ROBOTIQ_2F_85)
    assert not plan.ok and plan.grasp is None and plan.reason is not None
    assert "too wide" in plan.reason and "105 mm" in plan.reason and "85 mm stroke" in plan.reason
    narrow = plan_two_finger(
        _measured(thing, "demo-aurora"), _product(thing, "demo-aurora"), TwoFingerTool(stroke_mm=110)
    )
    assert narrow.ok
    assert plan_two_finger(_measured(thing, "demo-aurora"), _product(thing, "demo-aurora")).ok  # the cell's 2F-140
    forced = plan_two_finger(_measured(thing, "demo-aurora"), _product(thing, "demo-aurora"), finger_axis="x")
    assert not forced.ok and forced.reason is not None and "along the reading direction" in forced.reason
    assert "160 mm" in forced.reason and "140 mm stroke" in forced.reason  # 150 mm along the text + the margin


def test_the_products_own_brand_to_grasp_transform_is_used() -> None:
    thing = brand_up_box(JUNO, yaw_deg=-15.0)
    offset = translation((20.0, 0.0, -30.0))
    brand = _measured(thing, "demo-juno")
    g = plan_two_finger(brand, _product(thing, "demo-juno", T_brand_grasp=offset.tolist())).grasp
    assert g is not None
    np.testing.assert_allclose(g.T_world_grasp, brand.T_world_brand @ offset)
    # 20 mm along the reading direction and 30 mm deep: off the box's centre by exactly that
    expected = thing.T_world_obj[:3, 3] + 20.0 * brand.reading_world + 12.5 * brand.normal_world
    assert np.linalg.norm(g.T_world_tcp[:3, 3] - expected) <= 3.0


def test_a_product_standing_farther_back_than_the_fingers_reach_is_refused() -> None:
    size = {"width": 120.0, "depth": 160.0, "height": 60.0}  # the grasp 80 mm deep behind the brand name
    thing = Thing("box", size, brand_up_box().T_world_obj, BOX_REGION)
    brand = BrandPose(
        "demo-tall", thing.T_world_obj @ ProductGeometry("x", "box", size, BOX_REGION).obj_to_brand(), 0, 1, 100
    )
    plan = plan_two_finger(brand, ProductGeometry("demo-tall", "box", size, BOX_REGION))
    assert not plan.ok and plan.reason is not None and "too deep" in plan.reason


def test_bad_product_or_bin_input_names_the_field() -> None:
    with pytest.raises(ValueError, match="shape"):
        ProductGeometry("x", "sphere", {"radius": 3.0})
    with pytest.raises(ValueError, match=r"size_mm\.depth"):
        ProductGeometry("x", "box", {"width": 3.0, "height": 4.0})
    with pytest.raises(ValueError, match="T_brand_grasp"):
        ProductGeometry("x", "cylinder", {"radius": 3.0, "height": 4.0}, T_brand_grasp=[[1.0, 0.0], [0.0, 1.0]])
    thing = brand_up_box(JUNO)
    with pytest.raises(ValueError, match="product"):
        plan_two_finger(_measured(thing, "demo-juno"), _product(thing, "demo-aurora"))
    with pytest.raises(ValueError, match="finger_axis"):
        plan_two_finger(_measured(thing, "demo-juno"), _product(thing, "demo-juno"), finger_axis="z")
    assert math.isfinite(
        ProductGeometry("x", "cylinder", {"radius": 3.0, "height": 4.0}, CYLINDER_REGION).support_mm(
            np.array([0.0, 0.0, 1.0])
        )
    )
