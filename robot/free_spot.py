"""Where on a tote's floor an object can be set down clear of what already lies there, from one depth image.

The active method sets every object down "in the center of the other uncluttered tote" (the brand-name paper,
Sec. V); an object whose second pick failed stays there, and the next one set down on top of it lands tilted or
topples. So the centre is taken when it is clear, else the spot farthest from everything in the tote.

The depth image is back-projected into the tote's frame and binned on a grid of ``CELL_MM`` over its floor: a cell
is occupied where a point stands more than ``OCCUPIED_MM`` above the floor. The clearance of a spot is its distance
to the nearest occupied cell (the walls do not count: the spots are kept ``inset_mm`` inside them).

Units: millimetres; ``T_world_*`` in the cell's world frame; depth in mm (0: no reading).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from capture.hardware import Intrinsics
from robot.brand_pose import camera_points

CELL_MM = 5.0
OCCUPIED_MM = 15.0


def floor_clearance(
    depth_mm: NDArray[np.uint16],
    intrinsics: Intrinsics,
    T_world_cam: NDArray[np.float64],
    T_world_tote: NDArray[np.float64],
    inner_mm: tuple[float, float],
) -> NDArray[np.float64]:
    """Per grid cell of the tote's floor (rows along the tote's y, columns along x, ``CELL_MM`` apart, centred on
    the floor's centre), the distance in mm to the nearest cell where something stands on the floor (infinite when
    the floor is empty)."""
    z = depth_mm.astype(np.float64)
    z[z <= 0] = np.nan
    pts = camera_points(z, intrinsics).reshape(-1, 3)
    pts = pts[np.isfinite(pts[:, 2])]
    T_tote_cam = np.linalg.inv(T_world_tote) @ T_world_cam
    p = pts @ T_tote_cam[:3, :3].T + T_tote_cam[:3, 3]
    nx, ny = round(inner_mm[0] / CELL_MM), round(inner_mm[1] / CELL_MM)
    cols = np.floor((p[:, 0] + inner_mm[0] / 2) / CELL_MM).astype(int)
    rows = np.floor((p[:, 1] + inner_mm[1] / 2) / CELL_MM).astype(int)
    inside = (cols >= 0) & (cols < nx) & (rows >= 0) & (rows < ny) & (p[:, 2] > OCCUPIED_MM)
    occupied = np.zeros((ny, nx), np.uint8)
    occupied[rows[inside], cols[inside]] = 1
    if not occupied.any():
        return np.full((ny, nx), np.inf)
    free = (1 - occupied).astype(np.uint8)
    return np.asarray(cv2.distanceTransform(free, cv2.DIST_L2, 5), np.float64) * CELL_MM


def set_down_spots(
    depth_mm: NDArray[np.uint16],
    intrinsics: Intrinsics,
    T_world_cam: NDArray[np.float64],
    T_world_tote: NDArray[np.float64],
    inner_mm: tuple[float, float],
    need_mm: float,
    inset_mm: float = 60.0,
) -> list[tuple[float, float, float]]:
    """Spots (world x, y, floor z; mm) to set an object down on, best first: the floor's centre when nothing stands
    within ``need_mm`` of it, else the spot at least ``inset_mm`` inside the walls farthest from everything there,
    then the centre all the same (a set-down on top of another object beats none)."""
    clearance = floor_clearance(depth_mm, intrinsics, T_world_cam, T_world_tote, inner_mm)
    ny, nx = clearance.shape

    def world(col: float, row: float) -> tuple[float, float, float]:
        local = np.array([(col + 0.5) * CELL_MM - inner_mm[0] / 2, (row + 0.5) * CELL_MM - inner_mm[1] / 2, 0, 1])
        x, y, zf = (T_world_tote @ local)[:3]
        return float(x), float(y), float(zf)

    centre_row, centre_col = ny // 2, nx // 2
    x0, y0, z0 = (float(v) for v in T_world_tote[:3, 3])
    centre = (x0, y0, z0)
    if clearance[centre_row, centre_col] >= need_mm:
        return [centre]
    inset = round(inset_mm / CELL_MM)
    window = np.full_like(clearance, -1.0)
    if nx > 2 * inset and ny > 2 * inset:
        window[inset : ny - inset, inset : nx - inset] = clearance[inset : ny - inset, inset : nx - inset]
    row, col = np.unravel_index(int(np.argmax(window)), window.shape)
    if window[row, col] <= clearance[centre_row, centre_col]:
        return [centre]
    return [world(float(col), float(row)), centre]
