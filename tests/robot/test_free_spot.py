"""Where an object is set down in the uncluttered tote: from a depth image looking straight down on it."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from capture.hardware import Intrinsics
from robot.free_spot import floor_clearance, set_down_spots
from robot.sim_camera import looking_down

INTRINSICS = Intrinsics(615.0, 615.0, 320.0, 240.0, 640, 480)
TOTE = np.eye(4)
TOTE[:3, 3] = (330.0, 0.0, 0.0)
INNER = (200.0, 300.0)
CAMERA = looking_down((330.0, 0.0, 0.0), 700.0)


def _depth_with_block(
    centre_world: tuple[float, float] | None, half_mm: float = 40.0, height_mm: float = 80.0
) -> NDArray[np.uint16]:
    """A depth image of the tote's floor 700 mm below the camera, with a block standing at ``centre_world``."""
    h, w = INTRINSICS.height, INTRINSICS.width
    depth = np.full((h, w), 700.0)
    if centre_world is not None:
        # the block's top, projected: every pixel whose ray meets the top plane inside the block
        ys, xs = np.mgrid[0:h, 0:w] + 0.5
        z = 700.0 - height_mm
        rays = np.stack(
            [(xs - INTRINSICS.cx) / INTRINSICS.fx * z, (ys - INTRINSICS.cy) / INTRINSICS.fy * z, np.full_like(xs, z)],
            -1,
        )
        world = rays @ CAMERA[:3, :3].T + CAMERA[:3, 3]
        inside = (np.abs(world[..., 0] - centre_world[0]) < half_mm) & (
            np.abs(world[..., 1] - centre_world[1]) < half_mm
        )
        depth[inside] = z
    return depth.astype(np.uint16)


def test_an_empty_tote_gives_its_centre() -> None:
    spots = set_down_spots(_depth_with_block(None), INTRINSICS, CAMERA, TOTE, INNER, need_mm=90.0)
    assert spots == [(330.0, 0.0, 0.0)]
    assert np.isinf(floor_clearance(_depth_with_block(None), INTRINSICS, CAMERA, TOTE, INNER)).all()


def test_an_object_lying_in_the_centre_moves_the_spot_away_from_it() -> None:
    depth = _depth_with_block((330.0, 0.0))
    spots = set_down_spots(depth, INTRINSICS, CAMERA, TOTE, INNER, need_mm=90.0)
    assert len(spots) == 2 and spots[1] == (330.0, 0.0, 0.0)  # the centre stays the last resort
    x, y, _ = spots[0]
    # kept inside the walls by the inset, and as far from the block as that allows: toward one end of the tote
    assert 290.0 - 5.0 <= x <= 370.0 + 5.0 and 85.0 <= abs(y) <= 95.0
    assert np.hypot(x - 330.0, y) > 90.0
    clearance = floor_clearance(depth, INTRINSICS, CAMERA, TOTE, INNER)
    assert clearance[30, 20] == 0.0  # the block's own cells are occupied


def test_an_object_off_centre_leaves_the_centre_free() -> None:
    depth = _depth_with_block((330.0, 120.0), half_mm=20.0)
    assert set_down_spots(depth, INTRINSICS, CAMERA, TOTE, INNER, need_mm=60.0) == [(330.0, 0.0, 0.0)]
