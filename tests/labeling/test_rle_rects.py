"""Rectangles of many RLE masks at once equal each mask's rectangle fitted alone."""

from __future__ import annotations

import numpy as np
import pytest

from labeling.geometry import min_area_rect
from labeling.masks import RLE, mask_rle, polygon_rle
from labeling.rle_rects import rle_rects
from labeling.rle_runs import hull_points, rle_counts, runs_many


def _rles(seed: int) -> list[RLE]:
    rng = np.random.default_rng(seed)
    out: list[RLE] = []
    for i in range(200):
        if i % 3 == 0:  # a rotated quad, as brand names are
            cx, cy, w, h, a = rng.uniform(60, 580), rng.uniform(60, 420), *rng.uniform(10, 160, 2), rng.uniform(0, 6.3)
            c, s = np.cos(a), np.sin(a)
            quad = [(cx + sx * w / 2 * c - sy * h / 2 * s, cy + sx * w / 2 * s + sy * h / 2 * c) for sx, sy in
                    ((-1, -1), (1, -1), (1, 1), (-1, 1))]  # fmt: skip
            out.append(polygon_rle([quad], 640, 480))
        else:  # speckle of any density, including none
            hw = rng.integers(1, 70, 2)
            out.append(mask_rle(rng.random((int(hw[0]), int(hw[1]))) < rng.uniform(0.0, 1.0)))
        if i % 7 == 0:  # the uncompressed form of the same mask
            out[-1] = {"size": list(out[-1]["size"]), "counts": rle_counts(out[-1]).tolist()}
    out.append(mask_rle(np.zeros((6, 4), bool)))
    out.append(mask_rle(np.ones((40, 30), bool)))  # one run through every column
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_many_at_once_are_each_alone(seed: int) -> None:
    rles = _rles(seed)
    counts, owner = runs_many(rles)
    for i, rle in enumerate(rles):
        assert np.array_equal(counts[owner == i], rle_counts(rle))
    found = rle_rects(rles)
    assert len(found) == len(rles)
    for rle, rect in zip(rles, found, strict=True):
        points = hull_points(rle)
        if len(points) == 0:
            assert rect is None
            continue
        expected = min_area_rect(points)
        assert rect is not None
        assert (rect.width, rect.height) == pytest.approx((expected.width, expected.height), abs=1e-9)
        assert (rect.cx, rect.cy) == pytest.approx((expected.cx, expected.cy), abs=1e-9)
        assert rect.angle_deg == pytest.approx(expected.angle_deg, abs=1e-9)
        assert rect.near_square == expected.near_square


def test_no_masks_and_only_empty_masks() -> None:
    assert rle_rects([]) == []
    assert rle_rects([mask_rle(np.zeros((3, 3), bool))] * 2) == [None, None]
