"""Minimum-area rotated rectangles of many RLE masks at once, without decoding them.

Table II fits a rectangle to every matched brand name and its prediction: thousands of small masks, where one numpy
and one GEOS call per mask cost more than the geometry. Here the masks' hull candidates come from their runs in one
pass (:func:`labeling.rle_runs.hull_points_many`), GEOS takes every hull in one vectorised call, and the calipers
project each hull's vertices on each of its edges' axes for all hulls together. The result is, rectangle for
rectangle, :func:`labeling.geometry.min_area_rect` of the mask's pixel squares.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from numpy.typing import NDArray

from labeling.geometry import NEAR_SQUARE_RATIO, RotatedRect, wrap_angle
from labeling.masks import RLE
from labeling.rle_runs import hull_points_many

PAIRS_PER_PASS = 2_000_000  # vertex × edge projections held at once (about 16 MB per float array)
Floats = NDArray[np.float64]
Ints = NDArray[np.int64]


def rle_rects(rles: Sequence[RLE]) -> list[RotatedRect | None]:
    """The minimum-area rotated rectangle of each mask's pixel squares (pixels, origin top-left; long side
    ``width``, its angle in degrees counter-clockwise on screen in [-90, 90)); None for an empty mask."""
    points, owner = hull_points_many(rles)
    out: list[RotatedRect | None] = [None] * len(rles)
    if owner.size == 0:
        return out
    owned = np.bincount(owner, minlength=len(rles)) > 0
    present = np.flatnonzero(owned)
    dense = (np.cumsum(owned) - 1)[owner]
    hulls = shapely.convex_hull(shapely.linestrings(points, indices=dense))
    vertices, hull_of = shapely.get_coordinates(hulls, return_index=True)
    closing = np.append(hull_of[1:] != hull_of[:-1], True)  # each ring repeats its first vertex last
    vertices, hull_of = vertices[~closing], hull_of[~closing].astype(np.int64)
    for i, rect in zip(present.tolist(), _rects(vertices, hull_of, len(present)), strict=True):
        out[i] = rect
    return out


def _rects(vertices: Floats, hull_of: Ints, n_hulls: int) -> list[RotatedRect]:
    """Rotating calipers over every hull (vertices ``(N, 2)`` grouped by ``hull_of``, in ring order): for each
    edge direction u and its normal v, the hull's extent along both; the edge of least area spans the rectangle
    (the first such edge of its ring, as :func:`labeling.geometry.min_area_rect` takes)."""
    sizes = np.bincount(hull_of, minlength=n_hulls)
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    index = np.arange(hull_of.size)
    following = np.where(index + 1 == start[hull_of] + sizes[hull_of], start[hull_of], index + 1)
    edges = vertices[following] - vertices
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    u = edges / np.where(lengths > 0, lengths, 1.0)[:, None]
    v = np.stack([-u[:, 1], u[:, 0]], axis=1)
    lo_u, hi_u, lo_v, hi_v = _extents(vertices, hull_of, start, sizes, u, v)
    extent_u, extent_v = hi_u - lo_u, hi_v - lo_v
    area = np.where(lengths > 0, extent_u * extent_v, np.inf)
    least = np.minimum.reduceat(area, start)
    ties = np.flatnonzero(area == least[hull_of])
    _, first = np.unique(hull_of[ties], return_index=True)
    rects = []
    for k in ties[first].tolist():
        eu, ev = float(extent_u[k]), float(extent_v[k])
        mid_u, mid_v = (hi_u[k] + lo_u[k]) / 2.0, (hi_v[k] + lo_v[k]) / 2.0
        centre = mid_u * u[k] + mid_v * v[k]
        long_dir = u[k] if eu >= ev else v[k]
        long_side, short_side = max(eu, ev), min(eu, ev)
        angle = wrap_angle(math.degrees(math.atan2(-long_dir[1], long_dir[0])))
        near_square = short_side <= 0 or long_side / short_side < NEAR_SQUARE_RATIO
        rects.append(RotatedRect(float(centre[0]), float(centre[1]), long_side, short_side, angle, near_square))
    return rects


def _extents(
    vertices: Floats, hull_of: Ints, start: Ints, sizes: Ints, u: Floats, v: Floats
) -> tuple[Floats, Floats, Floats, Floats]:
    """Each edge's least and greatest projection of its hull's vertices on u and on v, in passes of at most
    :data:`PAIRS_PER_PASS` (vertex, edge) pairs: a hull of h vertices makes h² of them."""
    n = hull_of.size
    per_edge = sizes[hull_of]
    out = [np.empty(n) for _ in range(4)]
    pass_start = 0
    while pass_start < n:
        pairs = np.cumsum(per_edge[pass_start:])
        stop = pass_start + max(1, int(np.searchsorted(pairs, PAIRS_PER_PASS, side="right")))
        edge = np.arange(pass_start, stop)
        counts = per_edge[edge]
        offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
        pair_edge = np.repeat(edge, counts)
        pair_vertex = start[hull_of[pair_edge]] + np.arange(int(counts.sum())) - np.repeat(offsets, counts)
        x, y = vertices[pair_vertex, 0], vertices[pair_vertex, 1]
        on_u = x * u[pair_edge, 0] + y * u[pair_edge, 1]
        on_v = x * v[pair_edge, 0] + y * v[pair_edge, 1]
        out[0][edge] = np.minimum.reduceat(on_u, offsets)
        out[1][edge] = np.maximum.reduceat(on_u, offsets)
        out[2][edge] = np.minimum.reduceat(on_v, offsets)
        out[3][edge] = np.maximum.reduceat(on_v, offsets)
        pass_start = stop
    return out[0], out[1], out[2], out[3]
