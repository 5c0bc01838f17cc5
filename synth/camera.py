"""Pinhole cameras and pixel windows of their canvases.

Frames: world z up, tote floor at z = 0, millimetres. Cameras are given as ``T_world_cam`` in the OpenCV
convention (x right, y down, z forward); pixels have their origin at the top left of the canvas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

MARGIN = 0.5  # the enlarged canvas of the render-alone passes adds half the image size on every side
WINDOW_PAD_PX = 2  # around a projected bounding box: the rasteriser lights pixels whose centres fall inside
Window = tuple[int, int, int, int]  # x0, y0, x1, y1 in pixels of a canvas, origin top left, ends exclusive


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics (px) and ``T_world_cam`` (OpenCV axes, mm)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    T_world_cam: NDArray[np.float64]


def enlarged(cam: Camera) -> Camera:
    """The camera on a canvas enlarged by ``MARGIN`` on every side (same pose and focal length)."""
    mx, my = round(cam.width * MARGIN), round(cam.height * MARGIN)
    return Camera(cam.fx, cam.fy, cam.cx + mx, cam.cy + my, cam.width + 2 * mx, cam.height + 2 * my, cam.T_world_cam)


def central_window(cam: Camera) -> Window:
    """Where the view's own canvas lies inside its enlarged canvas."""
    mx, my = round(cam.width * MARGIN), round(cam.height * MARGIN)
    return mx, my, mx + cam.width, my + cam.height


def projected_window(corners_world: NDArray[np.float64], cam: Camera) -> Window | None:
    """The pixel box holding everything inside the convex hull of ``corners_world`` (mm) as ``cam`` sees it,
    clipped to the canvas; None when nothing of it is in the image. A point at or behind the camera gives the
    whole canvas (a perspective projection keeps convex hulls convex only in front of the camera)."""
    T_cam_world = np.linalg.inv(cam.T_world_cam)
    pts = corners_world @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    if np.any(pts[:, 2] <= 1.0):
        return 0, 0, cam.width, cam.height
    u = cam.fx * pts[:, 0] / pts[:, 2] + cam.cx
    v = cam.fy * pts[:, 1] / pts[:, 2] + cam.cy
    x0 = max(0, int(np.floor(u.min())) - WINDOW_PAD_PX)
    y0 = max(0, int(np.floor(v.min())) - WINDOW_PAD_PX)
    x1 = min(cam.width, int(np.ceil(u.max())) + WINDOW_PAD_PX)
    y1 = min(cam.height, int(np.ceil(v.max())) + WINDOW_PAD_PX)
    return (x0, y0, x1, y1) if x0 < x1 and y0 < y1 else None
