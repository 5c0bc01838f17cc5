"""Camera poses on a view sphere above the tote, aimed at its centre; SR300-like intrinsics."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from synth.camera import Camera

SR300 = {"fx": 615.0, "fy": 615.0, "cx": 320.0, "cy": 240.0, "width": 640, "height": 480}


def look_at(
    eye_mm: NDArray[np.float64], target_mm: NDArray[np.float64], up: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """``T_world_cam`` (OpenCV axes: z toward the target, y down the image) of a camera at ``eye``."""
    z = target_mm - eye_mm
    z = z / np.linalg.norm(z)
    up = np.array([0.0, 1.0, 0.0]) if up is None else up
    if abs(float(np.dot(z, up))) > 0.999:  # looking straight along "up": pick another reference
        up = np.array([1.0, 0.0, 0.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = -x, -y, z, eye_mm
    if np.linalg.det(T[:3, :3]) < 0:
        T[:3, 0] = -T[:3, 0]
    return T


def straight_down(height_mm: float) -> Camera:
    """A camera ``height_mm`` above the tote floor's centre looking straight down (image x = world x)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = height_mm
    return Camera(T_world_cam=T, **SR300)  # type: ignore[arg-type]


OVERHEAD_MARGIN = 1.15  # the tote's rim plus a margin fills the image


def overhead_camera(tote_mm: tuple[float, float, float]) -> Camera:
    """The robot cell's fixed camera straight above the tote's centre (image x = world x), as high as it must be for
    the tote's opening plus a 15% margin to fill the SR300-like image: the benchmark's one view per scene."""
    length, width, depth = tote_mm
    fit = max(length / (SR300["width"] / SR300["fx"]), width / (SR300["height"] / SR300["fy"]))
    return straight_down(depth + OVERHEAD_MARGIN * fit)


def view_sphere(
    count: int = 54,
    radius_mm: float = 650.0,
    elevations_deg: tuple[float, ...] = (50.0, 65.0, 80.0),
    target_mm: tuple[float, float, float] = (0.0, 0.0, 40.0),
) -> list[Camera]:
    """``count`` cameras in rings of equal elevation (azimuths staggered between rings), all aimed at the target."""
    per_ring = [
        count // len(elevations_deg) + (1 if i < count % len(elevations_deg) else 0) for i in range(len(elevations_deg))
    ]
    target = np.asarray(target_mm)
    cams = []
    for ring, (elevation, n) in enumerate(zip(elevations_deg, per_ring, strict=True)):
        e = np.radians(elevation)
        for k in range(n):
            a = 2 * np.pi * (k + 0.5 * ring) / n
            eye = target + radius_mm * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
            cams.append(Camera(T_world_cam=look_at(eye, target), **SR300))  # type: ignore[arg-type]
    return cams
