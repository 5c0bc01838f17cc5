"""Click-to-segment: one click on an object proposes its mask.

With depth, pixels are grown into RGB-D connected components as in NimbRo Picking's object proposals: two
neighbouring pixels connect when their 3D points are close (relative to depth), their normals agree or meet in a
convex edge (an object's faces meet convexly, an object and its support concavely), and their colours are alike.
Without depth, OpenCV's GrabCut runs in a window around the click. Holes (printed text) are filled: a proposal is
an object outline. Pixels are image coordinates (origin top-left); depth in mm; intrinsics in px.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

Mask = NDArray[np.bool_]


@dataclass(frozen=True)
class Thresholds:
    """When two neighbouring pixels belong to one object."""

    gap_per_mm: float = 0.02  # 3D gap allowed per mm of depth (≈ 12 mm at 600 mm)
    min_gap_mm: float = 3.0
    normal_deg: float = 8.0  # smoothed normals closer than this connect (flat); convex edges connect at any angle
    smoothing_px: float = 2.0  # Gaussian sigma of the depth the normals are computed from
    colour: float | None = 150.0  # Euclidean RGB distance of the smoothed image; None ignores colour
    search_px: int = 6  # a click on a boundary pixel snaps to the nearest inner pixel within this radius


@dataclass(frozen=True)
class Proposal:
    mask: Mask
    method: str  # "rgbd" or "grabcut"


def _points(z: NDArray[np.float32], fx: float, fy: float, cx: float, cy: float) -> NDArray[np.float32]:
    h, w = z.shape
    u = np.arange(w, dtype=np.float32)[None, :]
    v = np.arange(h, dtype=np.float32)[:, None]
    return np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=-1)


def _normals(points: NDArray[np.float32], step: int = 2) -> NDArray[np.float32]:
    """Unit normals facing the camera, from differences ``step`` px either side."""
    du = np.zeros_like(points)
    dv = np.zeros_like(points)
    du[:, step:-step] = points[:, 2 * step :] - points[:, : -2 * step]
    dv[step:-step] = points[2 * step :] - points[: -2 * step]
    n = np.cross(du, dv)
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
    facing = np.sum(n * points, axis=-1, keepdims=True) > 0
    return np.asarray(np.where(facing, -n, n), dtype=np.float32)


def _smoothed_depth(z: NDArray[np.float32], valid: Mask, sigma: float) -> NDArray[np.float32]:
    """Gaussian-smoothed depth over valid pixels only (1 mm quantisation makes raw normals useless)."""
    weight = cv2.GaussianBlur(valid.astype(np.float32), (0, 0), sigma)
    total = cv2.GaussianBlur(np.where(valid, z, 0).astype(np.float32), (0, 0), sigma)
    return np.where(valid, total / np.maximum(weight, 1e-6), 0).astype(np.float32)


def _connected(
    points: NDArray[np.float32],
    normals: NDArray[np.float32],
    colour: NDArray[np.float32],
    valid: Mask,
    a: tuple[slice, slice],
    b: tuple[slice, slice],
    t: Thresholds,
) -> Mask:
    gap = np.linalg.norm(points[a] - points[b], axis=-1)
    near = gap < np.maximum(t.min_gap_mm, t.gap_per_mm * points[a][..., 2])
    cos = np.sum(normals[a] * normals[b], axis=-1)
    smooth = cos > np.cos(np.radians(t.normal_deg))
    convex = np.sum((normals[a] - normals[b]) * (points[a] - points[b]), axis=-1) > 0
    ok = valid[a] & valid[b] & near & (smooth | convex)
    if t.colour is not None:
        ok &= np.linalg.norm(colour[a] - colour[b], axis=-1) < t.colour
    return np.asarray(ok)


def _fill_holes(mask: Mask) -> Mask:
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros(mask.shape, np.uint8)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return filled.astype(bool)


def _component_at(labels: NDArray[np.int32], x: int, y: int, radius: int) -> int:
    if labels[y, x] > 0:
        return int(labels[y, x])
    h, w = labels.shape
    y0, y1, x0, x1 = max(0, y - radius), min(h, y + radius + 1), max(0, x - radius), min(w, x + radius + 1)
    ys, xs = np.nonzero(labels[y0:y1, x0:x1])
    if len(xs) == 0:
        return 0
    nearest = int(np.argmin((ys + y0 - y) ** 2 + (xs + x0 - x) ** 2))
    return int(labels[ys[nearest] + y0, xs[nearest] + x0])


def rgbd_proposal(
    colour: NDArray[np.uint8],
    depth_mm: NDArray[np.uint16],
    intrinsics: tuple[float, float, float, float],
    x: int,
    y: int,
    t: Thresholds | None = None,
) -> Mask:
    """The RGB-D connected component under pixel (x, y), holes filled; empty when the click hits no surface."""
    t = t or Thresholds()
    z = cv2.medianBlur(depth_mm, 5).astype(np.float32)
    valid = z > 0
    points = _points(z, *intrinsics)  # the gap test needs the real steps at object edges: not smoothed
    normals = _normals(_points(_smoothed_depth(z, valid, t.smoothing_px), *intrinsics))
    smooth = cv2.GaussianBlur(colour, (5, 5), 0).astype(np.float32)
    right = _connected(points, normals, smooth, valid, (slice(None), slice(None, -1)), (slice(None), slice(1, None)), t)
    down = _connected(points, normals, smooth, valid, (slice(None, -1), slice(None)), (slice(1, None), slice(None)), t)
    inner = valid.copy()  # a pixel with a cut edge is a boundary pixel
    inner[:, :-1] &= right
    inner[:, 1:] &= right
    inner[:-1] &= down
    inner[1:] &= down
    _, found = cv2.connectedComponents(inner.astype(np.uint8), connectivity=4)
    labels = np.asarray(found, dtype=np.int32)
    chosen = _component_at(labels, x, y, t.search_px)
    if chosen == 0:
        return np.zeros(valid.shape, bool)
    region = labels == chosen
    grown = cv2.dilate(region.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & valid
    return _fill_holes(grown)


def grabcut_proposal(colour: NDArray[np.uint8], x: int, y: int, window_frac: float = 0.4, iterations: int = 4) -> Mask:
    """GrabCut in a window around (x, y) of ``window_frac`` of the image, the click a sure-foreground seed."""
    h, w = colour.shape[:2]
    half_w, half_h = int(w * window_frac / 2), int(h * window_frac / 2)
    x0, x1, y0, y1 = max(0, x - half_w), min(w, x + half_w), max(0, y - half_h), min(h, y + half_h)
    mask = np.full((h, w), cv2.GC_BGD, np.uint8)
    mask[y0:y1, x0:x1] = cv2.GC_PR_FGD
    cv2.circle(mask, (x, y), max(3, min(w, h) // 80), cv2.GC_FGD, -1)
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    bgr = cv2.cvtColor(np.ascontiguousarray(colour), cv2.COLOR_RGB2BGR)
    cv2.grabCut(bgr, mask, (0, 0, 0, 0), bgd, fgd, iterations, cv2.GC_INIT_WITH_MASK)
    fg = np.isin(mask, (cv2.GC_FGD, cv2.GC_PR_FGD)).astype(np.uint8)
    _, labels = cv2.connectedComponents(fg, connectivity=8)
    chosen = int(labels[y, x])
    return _fill_holes(labels == chosen) if chosen else np.zeros((h, w), bool)


def propose(
    colour: NDArray[np.uint8],
    depth_mm: NDArray[np.uint16] | None,
    intrinsics: tuple[float, float, float, float],
    x: int,
    y: int,
    t: Thresholds | None = None,
) -> Proposal:
    """The object under a click: RGB-D components when the view has depth at the click, else GrabCut."""
    if depth_mm is not None and depth_mm.any():
        mask = rgbd_proposal(colour, depth_mm, intrinsics, x, y, t)
        if mask.any():
            return Proposal(mask, "rgbd")
    return Proposal(grabcut_proposal(colour, x, y), "grabcut")
