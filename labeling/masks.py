"""Masks ↔ polygons, agreeing with pycocotools' rasterisation (pixel (i, j) covers [j, j+1) × [i, i+1)).

Masks are boolean ``(height, width)`` arrays; polygons are lists of parts in pixel coordinates.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np
import pycocotools.mask as mask_utils
from numpy.typing import NDArray
from shapely.geometry import MultiPolygon, box
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from labeling.geometry import Parts, Point, RotatedRect, min_area_rect

Mask = NDArray[np.bool_]
RLE = dict[str, Any]

DEFAULT_TOLERANCE_PX = 1.0
MITRE = 2  # shapely JOIN_STYLE.mitre: keeps pixel corners square


def polygon_rle(parts: Sequence[Sequence[Point | Sequence[float]]], width: int, height: int) -> RLE:
    """Run-length encoding (COCO, counts as str) of the union of the parts."""
    flat = [[float(c) for point in part for c in point] for part in parts]
    rle = mask_utils.merge(mask_utils.frPyObjects(flat, height, width))
    return _str_counts(rle)


def _str_counts(rle: RLE) -> RLE:
    counts = rle["counts"]
    return {"size": list(rle["size"]), "counts": counts.decode("ascii") if isinstance(counts, bytes) else counts}


def mask_rle(mask: Mask) -> RLE:
    return _str_counts(mask_utils.encode(np.asfortranarray(mask.astype(np.uint8))))


def rle_mask(rle: RLE) -> Mask:
    counts = rle["counts"]
    if isinstance(counts, list):  # uncompressed RLE, as COCO files may hold it
        h, w = rle["size"]
        rle = mask_utils.frPyObjects(rle, h, w)
    decoded: Mask = np.asarray(mask_utils.decode(rle), dtype=bool)
    return decoded


def polygon_mask(parts: Sequence[Sequence[Point | Sequence[float]]], width: int, height: int) -> Mask:
    """Rasterise a polygon exactly as pycocotools does."""
    return rle_mask(polygon_rle(parts, width, height))


def rle_area(rle: RLE) -> int:
    return int(mask_utils.area(rle))


def rle_bbox(rle: RLE) -> list[float]:
    """``[x, y, w, h]`` of the mask's pixels (COCO)."""
    return [float(v) for v in mask_utils.toBbox(rle)]


def _split_holes(shape: ShapelyPolygon) -> list[ShapelyPolygon]:
    """Cut a polygon with holes into hole-free pieces whose union is the same area (a horizontal cut per hole)."""
    if not shape.interiors:
        return [shape]
    y = shape.interiors[0].centroid.y
    x0, y0, x1, y1 = shape.bounds
    pieces = []
    for half in (box(x0 - 1, y0 - 1, x1 + 1, y), box(x0 - 1, y, x1 + 1, y1 + 1)):
        pieces.extend(_polygons(shape.intersection(half)))
    return [p for piece in pieces for p in _split_holes(piece)]


def _polygons(geometry: BaseGeometry) -> list[ShapelyPolygon]:
    if isinstance(geometry, ShapelyPolygon):
        return [geometry] if not geometry.is_empty else []
    if isinstance(geometry, MultiPolygon):
        return [g for g in geometry.geoms if not g.is_empty]
    return [g for g in getattr(geometry, "geoms", []) if isinstance(g, ShapelyPolygon) and not g.is_empty]


def mask_polygon(mask: Mask, tolerance_px: float = DEFAULT_TOLERANCE_PX, min_area_px: float = 1.0) -> Parts:
    """Polygon parts outlining the mask's pixels, simplified to within ``tolerance_px``.

    Contours run through pixel centres; they are moved out by half a pixel so that the outline follows pixel
    edges and rasterises back to the same pixels. Holes are cut out, and a part with a hole is split into
    hole-free parts (the polygon model has no holes).
    """
    u8 = np.ascontiguousarray(mask, dtype=np.uint8)
    contours, hierarchy = cv2.findContours(u8, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hierarchy is None:
        return []
    outers: list[BaseGeometry] = []
    holes: list[BaseGeometry] = []
    for contour, (_, _, _, parent) in zip(contours, hierarchy[0], strict=True):
        # Simplify the centre line first: a staircase edge's centres lie on the true edge, its outline does not.
        pts = contour.reshape(-1, 2).astype(np.float64) + 0.5
        if len(pts) < 3:  # fewer distinct points end in the zero-area branch below (np.unique was slow)
            centre: BaseGeometry = _point_or_line(pts)
        else:
            centre = ShapelyPolygon(pts).simplify(tolerance_px, preserve_topology=True)
            if centre.is_empty or centre.area == 0:
                centre = _point_or_line(pts)
        if parent < 0:
            outers.append(centre.buffer(0.5, join_style=MITRE))
        elif isinstance(centre, ShapelyPolygon) and not centre.is_empty:
            shrunk = centre.buffer(-0.5, join_style=MITRE)
            if not shrunk.is_empty:
                holes.append(shrunk)
    shape = unary_union(outers)
    if holes:
        shape = shape.difference(unary_union(holes))
    height, width = mask.shape
    shape = shape.intersection(box(0, 0, width, height))
    parts: Parts = []
    for polygon in _polygons(shape):
        for piece in _split_holes(polygon):
            piece = piece.simplify(0.01)  # drop collinear points the buffer left
            if piece.area < min_area_px or not isinstance(piece, ShapelyPolygon):
                continue
            coords = list(piece.exterior.coords)[:-1]
            parts.append([(float(x), float(y)) for x, y in coords])
    return parts


def _point_or_line(pts: NDArray[np.float64]) -> BaseGeometry:
    from shapely.geometry import LineString
    from shapely.geometry import Point as ShapelyPoint

    return ShapelyPoint(pts[0]) if len(np.unique(pts, axis=0)) == 1 else LineString(pts)


def largest_component(mask: Mask) -> Mask:
    """The largest 8-connected area of a mask (the paper keeps one area per object)."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if count <= 1:
        return np.zeros_like(mask, dtype=bool)
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return np.asarray(labels == best)


def mask_rotated_rect(mask: Mask) -> RotatedRect | None:
    """Rotated rectangle around the mask's pixels (their corners), or None for an empty mask."""
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return None
    corners = np.concatenate(
        [np.stack([xs + dx, ys + dy], axis=1) for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1))]
    ).astype(np.float64)
    return min_area_rect(corners)


def iou(a: Mask, b: Mask) -> float:
    """Pixel IoU of two masks; 0 when both are empty."""
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 0.0
