"""Fixtures of the simulated cell: one demo product in the tote, the default plan."""

from __future__ import annotations

import numpy as np
import pytest

from capture.cell import Cell
from capture.plan import ViewPlan, plan_views
from capture.sim import SimScene
from synth.poses import brand_rotation, resting_pose
from synth.products import demo_product
from synth.render import Placed


@pytest.fixture(scope="session")
def one_product_scene() -> SimScene:
    """Demo product 0 lying brand up at the centre of synth's tote."""
    product = demo_product(0)
    region = product.brand_region.as_dict()
    R = brand_rotation(product.shape, region, "up", 0.0)
    placed = Placed(
        1,
        product.shape,
        product.size_mm,
        product.faces,
        region,
        product.barcode_region.as_dict(),
        resting_pose(product.shape, product.size_mm, R, 0.0, 0.0),
    )
    return SimScene((placed,), (400.0, 300.0, 150.0))


@pytest.fixture(scope="session")
def default_plan() -> ViewPlan:
    return plan_views(Cell())


def top_of(scene: SimScene) -> float:
    """The height (mm) of the scene's first product's highest corner above the tote floor."""
    from synth.meshes import bounding_corners

    p = scene.placed[0]
    corners = bounding_corners(p.shape, p.size_mm) @ p.T_world_obj[:3, :3].T + p.T_world_obj[:3, 3]
    return float(np.max(corners[:, 2]))
