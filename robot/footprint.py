"""Which way a held object is long, from the view it was picked in: the set-down's turn about the vertical.

The uncluttered tote is 200 × 300 mm inside, and most products are longer than 200 mm one way or as long across
their diagonal (a 175 × 120 mm face turned 45° spans 209 mm). Set down as the cup happens to hold it, such an
object meets the tote's rim, the descent until contact stops there, and the object let go 100 mm up falls in on
a side, its brand name turned away from the camera above (replayed: a brand-up box, released with its underside on
the rim). Turned first so that its long side lies along the tote's long side, it meets the floor.

The long side is that of the held face's outline: the points of the object's mask within ``FACE_BAND_MM`` of the
plane through the suction point square to its normal (the face the cup holds; set down, the opposite face is the
footprint, the same outline on a box), their principal direction in that plane. On a lying cylinder the band is a
strip along its axis. Units: millimetres; ``T_world_*`` in the cell's world frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from capture.hardware import Intrinsics
from robot.brand_pose import camera_points, check_depth, check_pose

FACE_BAND_MM = 10.0  # a held face tilted in the clutter still has its points within this of its fitted plane
MIN_FACE_POINTS = 50
MIN_ELONGATION = 1.15  # the outline's principal spreads' ratio (its sides' ratio) under this: no long side


def long_axis(
    depth_mm: NDArray[np.generic],
    intrinsics: Intrinsics,
    mask: NDArray[np.bool_],
    T_world_cam: NDArray[np.float64],
    point_mm: NDArray[np.float64],
    normal: NDArray[np.float64],
) -> NDArray[np.float64] | None:
    """The direction (unit, world, square to ``normal``) of the long side of the face through ``point_mm`` (world)
    with outward ``normal`` (unit, world) of the object under ``mask`` seen in ``depth_mm`` (mm, 0: no reading) by
    a camera at ``T_world_cam``; None where the face seen is about as long as it is wide, or too little of it is
    seen."""
    T_world_cam = check_pose(T_world_cam, "T_world_cam")
    z = check_depth(depth_mm, intrinsics, 1.0)
    if mask.shape != z.shape:
        raise ValueError(f"mask: shape {mask.shape}, the depth image's is {z.shape}")
    cam = camera_points(z, intrinsics)[mask]
    cam = cam[np.isfinite(cam[:, 2])]
    world = cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    n = np.asarray(normal, np.float64) / np.linalg.norm(normal)
    offset = world - np.asarray(point_mm, np.float64)
    face = offset[np.abs(offset @ n) <= FACE_BAND_MM]
    if len(face) < MIN_FACE_POINTS:
        return None
    # two directions spanning the face's plane
    u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    flat = np.stack([face @ u, face @ v], axis=1)
    flat -= flat.mean(axis=0)
    values, vectors = np.linalg.eigh(flat.T @ flat / len(flat))  # ascending
    if values[1] < MIN_ELONGATION**2 * max(float(values[0]), 1e-9):  # spreads go as the sides squared
        return None
    axis = vectors[0, 1] * u + vectors[1, 1] * v
    return np.asarray(axis / np.linalg.norm(axis), np.float64)
