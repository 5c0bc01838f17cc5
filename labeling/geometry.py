"""Polygon geometry in pixel coordinates (origin top-left, x right, y down).

A label's polygon is a list of *parts* (one instance may be split by an occluder), each part a list of
``[x, y]`` points. Angles are in degrees, measured from the image horizontal, counter-clockwise *as seen on
screen* (a brand name rising to the right has a positive angle), wrapped to [-90, 90).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely import make_valid
from shapely.geometry import Polygon as ShapelyPolygon
from shapely.ops import unary_union

Point = tuple[float, float]
Part = list[Point]
Parts = list[Part]

NEAR_SQUARE_RATIO = 1.2
"""Below this long/short side ratio a rectangle has no reliable long side (DESIGN.md pitfalls)."""

MIN_AREA_PX = 1e-6


class GeometryError(ValueError):
    """Invalid geometry; ``field`` names where (e.g. ``polygon[1][3]``)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def _number(value: Any, field: str) -> float:
    # bool is an int subclass; "true" is not a coordinate.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise GeometryError(field, f"coordinate must be a number, got {type(value).__name__}")
    number = float(value)
    if not math.isfinite(number):
        raise GeometryError(field, f"coordinate must be finite, got {number}")
    return number


_COORDINATE_TYPES = (int, float)


def _checked_points(raw_part: list[Any], part_field: str, width: float, height: float) -> NDArray[np.float64]:
    """One part's points as an (n, 2) array, each checked as a pair of finite numbers inside the image.

    The usual input (lists of two JSON numbers) is checked by type in one pass and by value in numpy; anything
    else takes the point-by-point path, which names the first bad point.
    """
    exact = all(
        type(pt) is list and len(pt) == 2 and type(pt[0]) in _COORDINATE_TYPES and type(pt[1]) in _COORDINATE_TYPES
        for pt in raw_part
    )
    if exact:
        xy = np.array(raw_part, dtype=np.float64)
        inside = np.isfinite(xy).all(axis=1) & (xy >= 0).all(axis=1) & (xy[:, 0] <= width) & (xy[:, 1] <= height)
        if inside.all():
            return xy
        first = int(np.flatnonzero(~inside)[0])
        raw_part = raw_part[first:]  # the slow path below finds and names it
        offset = first
    else:
        offset = 0
    out: list[Point] = []
    for i, raw_point in enumerate(raw_part, start=offset):
        point_field = f"{part_field}[{i}]"
        if not isinstance(raw_point, list | tuple) or len(raw_point) != 2:
            raise GeometryError(point_field, "must be a pair [x, y]")
        x = _number(raw_point[0], point_field)
        y = _number(raw_point[1], point_field)
        if not (0.0 <= x <= width and 0.0 <= y <= height):
            raise GeometryError(point_field, f"point ({x:g}, {y:g}) lies outside the {width} × {height} image")
        out.append((x, y))
    return np.asarray(out, dtype=np.float64)


def validate_polygon(
    raw: Any,
    width: float,
    height: float,
    field: str = "polygon",
    max_vertices: int | None = None,
    max_parts: int | None = None,
) -> Parts:
    """Check and normalise a multi-part polygon against an image of ``width`` × ``height`` px.

    Each part needs at least 3 points of finite numbers inside [0, width] × [0, height], must not
    intersect itself and must enclose a positive area. With ``max_vertices`` (all parts together) and
    ``max_parts``, a bigger polygon is refused before any point is looked at. Raises :class:`GeometryError`
    naming the field.
    """
    if not isinstance(raw, list) or not raw:
        raise GeometryError(field, "must be a non-empty list of parts, each a list of [x, y] points")
    if max_parts is not None and len(raw) > max_parts:
        raise GeometryError(field, f"has {len(raw)} parts; a label may have at most {max_parts}")
    if max_vertices is not None:
        total = sum(len(part) if isinstance(part, list) else 0 for part in raw)
        if total > max_vertices:
            raise GeometryError(field, f"has {total} vertices; a label may have at most {max_vertices}")
    parts: Parts = []
    for p, raw_part in enumerate(raw):
        part_field = f"{field}[{p}]"
        if not isinstance(raw_part, list):
            raise GeometryError(part_field, "must be a list of [x, y] points")
        if len(raw_part) < 3:
            raise GeometryError(part_field, f"has {len(raw_part)} points; a polygon needs at least 3")
        xy = _checked_points(raw_part, part_field, width, height)
        if np.linalg.matrix_rank(xy - xy.mean(axis=0), tol=1e-9) < 2:
            raise GeometryError(part_field, "has zero area (all points on one line)")
        shape = shapely.polygons(xy)
        if not shapely.is_valid(shape):
            raise GeometryError(part_field, "intersects itself")
        if shapely.area(shape) < MIN_AREA_PX:
            raise GeometryError(part_field, "has zero area")
        parts.append(list(map(tuple, xy.tolist())))
    return parts


def part_area(part: Sequence[Point]) -> float:
    """Unsigned shoelace area of one part, px²."""
    xy = np.asarray(part, dtype=np.float64)
    x, y = xy[:, 0], xy[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


def polygon_area(parts: Sequence[Sequence[Point]]) -> float:
    """Area of the union of the parts, px² (overlapping parts are counted once)."""
    if len(parts) == 1:
        return part_area(parts[0])
    union = unary_union([make_valid(ShapelyPolygon(p)) for p in parts])
    return float(union.area)


def polygon_bbox(parts: Sequence[Sequence[Point]]) -> list[float]:
    """Axis-aligned box ``[x, y, w, h]`` in px (COCO order)."""
    xy = np.concatenate([np.asarray(p, dtype=np.float64) for p in parts])
    x0, y0 = xy.min(axis=0)
    x1, y1 = xy.max(axis=0)
    return [float(x0), float(y0), float(x1 - x0), float(y1 - y0)]


@dataclass(frozen=True)
class RotatedRect:
    """A rotated rectangle: centre (px), long side ``width`` and short side ``height`` (px), long-side angle."""

    cx: float
    cy: float
    width: float
    height: float
    angle_deg: float
    near_square: bool

    def corners(self) -> list[Point]:
        """The four corners in pixel coordinates, counter-clockwise on screen from the long side's right end."""
        theta = math.radians(self.angle_deg)
        ux, uy = math.cos(theta), -math.sin(theta)  # long-side direction in image axes (y down)
        vx, vy = -uy, ux
        hw, hh = self.width / 2.0, self.height / 2.0
        return [
            (self.cx + sx * hw * ux + sy * hh * vx, self.cy + sx * hw * uy + sy * hh * vy)
            for sx, sy in ((1, -1), (1, 1), (-1, 1), (-1, -1))
        ]


def wrap_angle(angle_deg: float) -> float:
    """Wrap an undirected line angle to [-90, 90) degrees."""
    return float((angle_deg + 90.0) % 180.0 - 90.0)


def delta_theta(a_deg: float, b_deg: float) -> float:
    """Smallest difference between two undirected line angles, degrees in [0, 90]."""
    d = abs(a_deg - b_deg) % 180.0
    return float(min(d, 180.0 - d))


def _convex_hull(xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hull vertices without the closing repeat.

    Only a column's lowest and highest point can be a hull vertex, so the points are cut down to those first
    (a mask's tens of thousands of pixel corners become a few hundred), then GEOS takes the hull.
    """
    candidates = xy
    if len(xy) > 64:
        pts = xy[np.lexsort((xy[:, 1], xy[:, 0]))]
        starts = np.flatnonzero(np.r_[True, pts[1:, 0] != pts[:-1, 0]])
        ends = np.r_[starts[1:], len(pts)] - 1
        candidates = np.concatenate([pts[starts], pts[ends]])
    if len(candidates) < 3:
        return np.unique(candidates, axis=0)
    # one line string through the candidates: GEOS builds it from the array at once (a multipoint of tens of
    # thousands of points costs tens of milliseconds to build), and its hull is the points' hull
    hull = shapely.convex_hull(shapely.linestrings(candidates))
    if not isinstance(hull, ShapelyPolygon):  # fewer than 3 distinct or collinear points
        return np.unique(candidates, axis=0)
    return np.asarray(hull.exterior.coords, dtype=np.float64)[:-1]


SMALL_HULL = 64  # hulls of at most this many vertices are projected all pairs (64 × 64 products)


def _caliper_extents(
    hull: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """For each hull edge's direction u (unit) and its normal v = (-u_y, u_x): the hull's least and greatest
    projection on u and on v. Rotating calipers, vectorised: a convex polygon's support point in a direction is
    found by binary search over its edges' normal angles, which increase around it; O(h log h) time and O(h)
    memory for a hull of h vertices (the all-pairs projection matrix was h × h: 3.9 GB for 15,000 points)."""
    if _signed_area(hull) < 0:
        hull = hull[::-1]
    edges = np.concatenate([hull[1:], hull[:1]]) - hull  # np.roll, without its per-call overhead
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    keep = lengths > 0
    hull, edges, lengths = hull[keep], edges[keep], lengths[keep]
    u = edges / lengths[:, None]
    n = len(hull)
    if n <= SMALL_HULL:  # every vertex on every edge's axes at once: cheaper than the search below for small hulls
        v = np.stack([-u[:, 1], u[:, 0]], axis=1)
        on_u, on_v = hull @ u.T, hull @ v.T
        return u, on_u.min(axis=0), on_u.max(axis=0), on_v.min(axis=0), on_v.max(axis=0)
    # Edge k runs from vertex k to k + 1; vertex j is the support point for the directions between the outward
    # normals of edges j - 1 and j. The normals' angles, unwrapped to increase, over three turns for the lookups.
    normal = np.unwrap(np.arctan2(edges[:, 1], edges[:, 0]) - np.pi / 2)
    turns = np.concatenate([normal - 2 * np.pi, normal, normal + 2 * np.pi])

    def support(angle: NDArray[np.float64]) -> NDArray[np.intp]:
        return np.asarray(np.searchsorted(turns, angle) % n, dtype=np.intp)

    theta = normal + np.pi / 2  # each edge's own direction
    along_u = support(theta)
    against_u = support(theta + np.pi)
    along_v = support(theta + np.pi / 2)  # v points into the polygon (left of a counter-clockwise edge)
    v = np.stack([-u[:, 1], u[:, 0]], axis=1)
    hi_u = np.einsum("ij,ij->i", hull[along_u], u)
    lo_u = np.einsum("ij,ij->i", hull[against_u], u)
    hi_v = np.einsum("ij,ij->i", hull[along_v], v)
    lo_v = np.einsum("ij,ij->i", hull, v)  # the edge itself lies on the rectangle's side
    return u, lo_u, hi_u, lo_v, hi_v


def _signed_area(ring: NDArray[np.float64]) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return float(np.dot(x[:-1], y[1:]) + x[-1] * y[0] - np.dot(y[:-1], x[1:]) - y[-1] * x[0]) / 2.0


def min_area_rect(points: Sequence[Point] | NDArray[np.floating[Any]]) -> RotatedRect:
    """Minimum-area rotated rectangle of a point set (rotating calipers over the convex hull).

    Our own code rather than ``cv2.minAreaRect``, whose angle range and width/height assignment changed
    across OpenCV versions; the long side is reported as ``width`` and its angle wrapped to [-90, 90).
    """
    xy = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    hull = _convex_hull(xy)
    span = float(np.ptp(hull, axis=0).max()) if len(hull) else 0.0
    if len(hull) < 3 or abs(_signed_area(hull)) <= 1e-9 * span * span:  # collinear, up to rounding
        hull = hull[np.lexsort((hull[:, 1], hull[:, 0]))]
        # Degenerate (points on a line): a zero-height rectangle along the segment between its two end points.
        # ``hull`` is sorted lexicographically (x, then y), which is the order along any line, so its first and
        # last rows are the ends; per-axis min/max would lose the sign of a line rising to the right.
        p0, p1 = hull[0], hull[-1]
        d = p1 - p0
        length = float(math.hypot(*d))
        angle = wrap_angle(math.degrees(math.atan2(-d[1], d[0]))) if length > 0 else 0.0
        c = (p0 + p1) / 2.0
        return RotatedRect(float(c[0]), float(c[1]), length, 0.0, angle, True)
    u, lo_u, hi_u, lo_v, hi_v = _caliper_extents(hull)
    v = np.stack([-u[:, 1], u[:, 0]], axis=1)
    extent_u, extent_v = hi_u - lo_u, hi_v - lo_v
    best = int(np.argmin(extent_u * extent_v))
    eu, ev = float(extent_u[best]), float(extent_v[best])
    mid_u = (hi_u[best] + lo_u[best]) / 2.0
    mid_v = (hi_v[best] + lo_v[best]) / 2.0
    centre = mid_u * u[best] + mid_v * v[best]
    long_dir = u[best] if eu >= ev else v[best]
    long_side, short_side = max(eu, ev), min(eu, ev)
    angle = wrap_angle(math.degrees(math.atan2(-long_dir[1], long_dir[0])))
    near_square = short_side <= 0 or long_side / short_side < NEAR_SQUARE_RATIO
    return RotatedRect(float(centre[0]), float(centre[1]), long_side, short_side, angle, near_square)


def polygon_rotated_rect(parts: Sequence[Sequence[Point]]) -> RotatedRect:
    """Rotated rectangle enclosing every part of a polygon."""
    return min_area_rect(np.concatenate([np.asarray(p, dtype=np.float64) for p in parts]))
