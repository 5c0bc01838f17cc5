"""The cell's camera renders the products where the simulation says they are, and labels what it rendered."""

from __future__ import annotations

import numpy as np
import pytest

from capture.hardware import Intrinsics
from labeling.vocabulary import LabelKind
from robot.sim_camera import CellCamera, looking_down
from synth.poses import brand_rotation, resting_pose
from synth.products import demo_product
from synth.render import Placed

INTRINSICS = Intrinsics(300.0, 300.0, 160.0, 120.0, 320, 240)


def _placed(index: int, instance: int, x_mm: float) -> Placed:
    product = demo_product(index)
    region = product.brand_region.as_dict()
    R = brand_rotation(product.shape, region, "up", 0.0)
    T = resting_pose(product.shape, product.size_mm, R, x_mm, 0.0)
    return Placed(instance, product.shape, product.size_mm, product.faces, region, product.barcode_region.as_dict(), T)


def test_a_product_moved_by_the_simulation_is_seen_where_it_went() -> None:
    placed = _placed(0, 1, -80.0)
    poses = {1: placed.T_world_obj.copy()}
    camera = CellCamera([placed], (400.0, 300.0, 150.0), looking_down((0, 0, 0), 700.0), INTRINSICS, lambda: poses)
    try:
        before = camera.capture()
        labels = camera.ground_truth()
        objects = [lb for lb in labels if lb.kind is LabelKind.object]
        assert [lb.instance for lb in objects] == [1]
        xs_before = np.concatenate([np.asarray(p)[:, 0] for p in objects[0].parts])
        moved = placed.T_world_obj.copy()
        moved[0, 3] += 160.0  # world +x is image +x for this camera
        poses[1] = moved
        after = camera.capture()
        xs_after = np.concatenate([np.asarray(p)[:, 0] for p in camera.ground_truth()[0].parts])
        # 160 mm at ~ 600 mm depth, f = 300 px: about 80 px to the right
        assert 60 < float(xs_after.mean() - xs_before.mean()) < 100
        assert not np.array_equal(before.colour, after.colour)
        assert before.depth.dtype == np.uint16 and before.depth.shape == (240, 320)
        # the top of the product is nearer than the tote floor 700 mm below the camera
        assert 0 < int(before.depth[before.depth > 0].min()) < 700
        brands = [lb for lb in camera.ground_truth() if lb.kind is LabelKind.brandname]
        assert len(brands) == 1 and brands[0].reading_deg is not None
    finally:
        camera.close()


def test_bad_camera_inputs_are_named() -> None:
    with pytest.raises(ValueError, match="height_mm"):
        looking_down((0, 0, 0), -5.0)
    with pytest.raises(ValueError, match="T_world_cam"):
        CellCamera([], (400.0, 300.0, 150.0), np.eye(3), INTRINSICS, dict)
    camera = CellCamera([_placed(0, 1, 0.0)], (400.0, 300.0, 150.0), looking_down((0, 0, 0), 700.0), INTRINSICS, dict)
    with pytest.raises(RuntimeError, match="no frame"):
        camera.ground_truth()
    stray = CellCamera(
        [_placed(0, 1, 0.0)], (400.0, 300.0, 150.0), looking_down((0, 0, 0), 700.0), INTRINSICS, lambda: {7: np.eye(4)}
    )
    with pytest.raises(KeyError, match="instance"):
        stray.capture()
    stray.close()
