"""Object orientations that put a product's brand name facing up or down (mm, world z up)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

# Outward normal n, texture-right u and texture-down v of each box face (object frame: front = -y, top = +z).
BOX_FACE_AXES = {
    "front": ((0, -1, 0), (1, 0, 0), (0, 0, -1)),
    "back": ((0, 1, 0), (-1, 0, 0), (0, 0, -1)),
    "left": ((-1, 0, 0), (0, -1, 0), (0, 0, -1)),
    "right": ((1, 0, 0), (0, 1, 0), (0, 0, -1)),
    "top": ((0, 0, 1), (1, 0, 0), (0, -1, 0)),
    "bottom": ((0, 0, -1), (1, 0, 0), (0, 1, 0)),
}


def brand_axes(
    shape: str, region: Mapping[str, Any]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(n, u, v) at the brand region's centre in the object frame."""
    if shape == "box":
        n, u, v = (np.asarray(a, dtype=np.float64) for a in BOX_FACE_AXES[region["face"]])
        return n, u, v
    phi = math.pi * (region["u0"] + region["u1"])  # 2π × the centre's u
    n = np.array([math.cos(phi), math.sin(phi), 0.0])
    u = np.array([-math.sin(phi), math.cos(phi), 0.0])
    return n, u, np.array([0.0, 0.0, -1.0])


def brand_centre(shape: str, size_mm: Mapping[str, float], region: Mapping[str, Any]) -> NDArray[np.float64]:
    """The brand region's centre on the product's surface, object frame (mm)."""
    uc, vc = (region["u0"] + region["u1"]) / 2, (region["v0"] + region["v1"]) / 2
    if shape == "box":
        half = np.array([size_mm["width"], size_mm["depth"], size_mm["height"]]) / 2
        n, u, v = brand_axes(shape, region)
        # the face's centre, then along the face's texture axes by the region centre's offset from the middle
        extent_u, extent_v = float(np.abs(u) @ half) * 2, float(np.abs(v) @ half) * 2
        centre: NDArray[np.float64] = (
            n * float(np.abs(n) @ half) + (uc - 0.5) * extent_u * u + (vc - 0.5) * extent_v * v
        )
        return centre
    phi = 2 * math.pi * uc
    r, h = size_mm["radius"], size_mm["height"]
    return np.array([r * math.cos(phi), r * math.sin(phi), h / 2 - vc * h])


def brand_rotation(shape: str, region: Mapping[str, Any], facing: str, yaw_deg: float = 0.0) -> NDArray[np.float64]:
    """``R_world_obj`` turning the brand's normal up (or down) with its text along world +x, then ``yaw_deg``
    counter-clockwise about world z (seen from above, which is counter-clockwise on a top-down image too)."""
    n, u, v = brand_axes(shape, region)
    R = np.stack([u, -v, n])
    if facing == "down":
        R = np.diag([1.0, -1.0, -1.0]) @ R
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    out: NDArray[np.float64] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R
    return out


def half_height(shape: str, size_mm: dict[str, float], R: NDArray[np.float64]) -> float:
    """Half the extent along world z of the rotated object."""
    if shape == "box":
        half = np.array([size_mm["width"], size_mm["depth"], size_mm["height"]]) / 2
        return float(np.abs(R[2]) @ half)
    axis_z = abs(R[2, 2])
    return float(size_mm["height"] / 2 * axis_z + size_mm["radius"] * math.sqrt(max(0.0, 1 - axis_z**2)))


def resting_pose(
    shape: str, size_mm: dict[str, float], R: NDArray[np.float64], x_mm: float, y_mm: float
) -> NDArray[np.float64]:
    """``T_world_obj`` of the object resting on the floor (z = 0) at (x, y)."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (x_mm, y_mm, half_height(shape, size_mm, R))
    return T
