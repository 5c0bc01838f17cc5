"""Our polygons ↔ labelme's, so that labelme's ``shape_to_mask`` covers the pixels ours cover.

Ours run along pixel edges: pixel (i, j) is in when its centre (j + 0.5, i + 0.5) is inside (pycocotools' rule).
labelme rasterises with Pillow, which truncates every vertex to an integer and then fills every integer point
inside *or on* that polygon (pixel centres at integers): a 10 × 10 px square of ours, (10, 10)–(20, 20), covers
11 × 11 = 121 px there, and shifting it by half a pixel does not help (9.5 truncates to 9). The conversion is an
inward offset of every edge by :data:`INSET_PX` (for the border Pillow adds) and a shift by −:data:`SHIFT_PX`
(measured on rendered labels: the pair that brings Pillow's pixels closest to ours): the square becomes
(10, 10)–(19.5, 19.5), truncated (10, 10)–(19, 19), and covers our 100 px.

The offset is a mitre offset: each edge moves along its normal and keeps its direction, so the inverse (an
outward offset by the same distance) gives back the vertices exactly. A part whose inward offset would flip an
edge (a spike shorter than the offset) is written shifted only, and says so in the shape (:data:`OFFSET_KEY`: 0);
files from labelme itself carry no such key and are read with the default offset.

Truncation still costs up to a pixel per vertex, which on a thin brand name is several per cent of its pixels.
:func:`fit_points` therefore cuts edges longer than :data:`SUBDIVIDE_PX` and picks, vertex by vertex, the
integer point (of the 3 × 3 around the truncated one) that makes Pillow's mask closest to ours; the exact vertices
ride along in the shape (:data:`EXACT_KEY`). Read back, a shape whose points still lie where :func:`fit_points`
put them (within :data:`EDITED_PX`) gives the exact vertices; one moved in labelme gives its new points.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from PIL import Image, ImageDraw

from labeling.geometry import Part
from labeling.masks import polygon_mask

INSET_PX = 0.25
SHIFT_PX = 0.25
OFFSET_KEY = "textpnp:inset_px"
EXACT_KEY = "textpnp:points"
EDITED_PX = 2.01  # a fitted point lies within 2 px of the converted vertex; farther, a person moved it
FIT_SWEEPS = 4
SUBDIVIDE_PX = 10.0  # long edges get a point every 10 px: integer points follow a slanted edge only that closely
MARGIN_PX = 3


def _offset(part: Sequence[tuple[float, float]], distance: float) -> Part | None:
    """``part`` with every edge moved ``distance`` px inwards (outwards when negative), mitre joints; None when an
    edge would flip or vanish."""
    pts = np.asarray(part, dtype=np.float64)
    n = len(pts)
    nxt = np.roll(pts, -1, axis=0)
    edges = nxt - pts
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    if n < 3 or (lengths < 1e-9).any():
        return None
    area2 = float(np.sum(pts[:, 0] * nxt[:, 1] - nxt[:, 0] * pts[:, 1]))
    if abs(area2) < 1e-12:
        return None
    t = edges / lengths[:, None]
    normal = np.stack([-t[:, 1], t[:, 0]], axis=1) * (1.0 if area2 > 0 else -1.0)  # pointing inside
    c = np.sum(normal * pts, axis=1) + distance  # edge i's offset line: normal_i · p = c_i
    out = np.empty_like(pts)
    for i in range(n):
        a, b = normal[i - 1], normal[i]
        det = a[0] * b[1] - a[1] * b[0]
        if abs(det) < 1e-9:  # collinear edges: the vertex moves along the shared normal
            out[i] = pts[i] + distance * b
        else:
            ca, cb = c[i - 1], c[i]
            out[i] = ((ca * b[1] - a[1] * cb) / det, (a[0] * cb - ca * b[0]) / det)
    moved = np.roll(out, -1, axis=0) - out
    if (np.sum(moved * t, axis=1) <= 1e-9).any():  # an edge flipped or vanished
        return None
    return [(float(x), float(y)) for x, y in out]


def to_labelme(part: Sequence[tuple[float, float]]) -> tuple[list[list[float]], float]:
    """labelme points of our ``part`` and the inset used (:data:`INSET_PX`, or 0 when the part is too thin)."""
    inset = _offset(part, INSET_PX)
    used = INSET_PX if inset is not None else 0.0
    return [[x - SHIFT_PX, y - SHIFT_PX] for x, y in (inset if inset is not None else part)], used


def from_labelme(points: Sequence[tuple[float, float]], inset: float = INSET_PX) -> Part:
    """Our part of labelme ``points`` written with ``inset`` (labelme's own files: the default)."""
    shifted = [(x + SHIFT_PX, y + SHIFT_PX) for x, y in points]
    if not inset:
        return shifted
    grown = _offset(shifted, -inset)
    return grown if grown is not None else shifted


def rectangle_from_labelme(corner: tuple[float, float], other: tuple[float, float]) -> Part:
    """Our part covering exactly the pixels labelme's ``shape_to_mask`` fills for a rectangle of two corners.

    Pillow's ``rectangle`` truncates both corners and fills every pixel from the lower to the upper one inclusive
    (a rectangle (10, 10)–(19, 19) covers 10 × 10 px), so ours runs along the edges of those pixels: from the lower
    truncated corner to the upper one plus a pixel. Sub-pixel corners are lost, as they are in labelme's own masks.
    """
    x0, x1 = sorted((math.floor(corner[0]), math.floor(other[0])))
    y0, y1 = sorted((math.floor(corner[1]), math.floor(other[1])))
    return [(x0, y0), (x1 + 1, y0), (x1 + 1, y1 + 1), (x0, y1 + 1)]


def pillow_mask(points: Sequence[Sequence[float]], width: int, height: int) -> NDArray[np.bool_]:
    """The pixels labelme's ``shape_to_mask`` gives a polygon of ``points`` (Pillow, fill and outline)."""
    image = Image.new("L", (width, height))
    ImageDraw.Draw(image).polygon([(float(x), float(y)) for x, y in points], fill=1, outline=1)
    return np.asarray(image, dtype=bool)


def _pieces(part: Sequence[tuple[float, float]], step: float) -> list[int]:
    """How many pieces :func:`subdivided` cuts each edge of ``part`` into."""
    pts = np.asarray(part, dtype=np.float64)
    lengths = np.hypot(*(np.roll(pts, -1, axis=0) - pts).T)
    if not np.isfinite(lengths).all():
        raise ValueError("points must be finite")
    return [max(1, int(np.ceil(length / step))) for length in lengths]


def subdivided(part: Sequence[tuple[float, float]], step: float = SUBDIVIDE_PX) -> Part:
    """``part`` with points inserted at equal spacing (at most ``step`` px) along each longer edge."""
    out: Part = []
    for i, k in enumerate(_pieces(part, step)):
        (ax, ay), (bx, by) = part[i], part[(i + 1) % len(part)]
        out += [(ax + (bx - ax) * j / k, ay + (by - ay) * j / k) for j in range(k)]
    return out


def fit_points(part: Sequence[tuple[float, float]]) -> tuple[list[list[int]], float]:
    """Integer labelme points for our ``part`` (:func:`subdivided`) whose Pillow mask is closest to ours (greedy,
    vertex by vertex from :func:`to_labelme`'s), and the inset of the start (see :func:`to_labelme`)."""
    start, inset = to_labelme(subdivided(part))
    xs = [x for x, _ in part]
    ys = [y for _, y in part]
    x0, y0 = int(np.floor(min(xs))) - MARGIN_PX, int(np.floor(min(ys))) - MARGIN_PX
    w, h = int(np.ceil(max(xs))) + MARGIN_PX - x0, int(np.ceil(max(ys))) + MARGIN_PX - y0
    ours = polygon_mask([[(x - x0, y - y0) for x, y in part]], w, h)
    pts = [[int(np.floor(x)) - x0, int(np.floor(y)) - y0] for x, y in start]
    home = [list(q) for q in pts]  # each point stays within the 3 × 3 around its truncated start

    def error(candidate: list[list[int]], box: tuple[int, int, int, int]) -> int:
        """Pixels of Pillow's mask that differ from ours inside ``box`` (left, top, right, bottom)."""
        left, top, right, bottom = box
        theirs = pillow_mask([(x - left, y - top) for x, y in candidate], right - left, bottom - top)
        return int((theirs ^ ours[top:bottom, left:right]).sum())

    for _ in range(FIT_SWEEPS):
        improved = False
        for i in range(len(pts)):
            here, home_x, home_y = pts[i], home[i][0], home[i][1]
            # moving point i changes pixels only near it and its neighbours: count there
            near = [pts[i - 1], pts[(i + 1) % len(pts)], [home_x - 1, home_y - 1], [home_x + 1, home_y + 1]]
            box = (
                max(0, min(q[0] for q in near) - 1),
                max(0, min(q[1] for q in near) - 1),
                min(w, max(q[0] for q in near) + 2),
                min(h, max(q[1] for q in near) + 2),
            )
            best = error(pts, box)
            if best == 0:
                continue  # already Pillow's pixels are ours here
            for dx, dy in ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)):
                candidate = [here[0] + dx, here[1] + dy]
                if abs(candidate[0] - home_x) > 1 or abs(candidate[1] - home_y) > 1:
                    continue
                pts[i] = candidate
                e = error(pts, box)
                if e < best:
                    best, here, improved = e, candidate, True
            pts[i] = here
        if not improved:
            break
    return [[x + x0, y + y0] for x, y in pts], inset


def exact_points(shape: dict[str, Any], points: Sequence[tuple[float, float]]) -> Part | None:
    """The exact vertices a shape of ours carries, when its ``points`` were not moved since (None otherwise)."""
    exact = shape.get(EXACT_KEY)
    if not isinstance(exact, list) or len(exact) < 3:
        return None
    try:
        part = [(float(x), float(y)) for x, y in exact]
        if sum(_pieces(part, SUBDIVIDE_PX)) != len(points):  # counted first: a hostile file cannot make us cut
            return None  # an edge into millions of points
    except (TypeError, ValueError):
        return None
    start, _ = to_labelme(subdivided(part))
    moved = max(max(abs(a - p), abs(b - q)) for (a, b), (p, q) in zip(start, points, strict=True))
    return part if moved <= EDITED_PX else None
