"""Runs read from COCO RLEs without decoding: the counts pycocotools wrote, and the hull of the mask's pixels."""

from __future__ import annotations

import numpy as np
import pycocotools.mask as mask_utils
import pytest

from labeling.geometry import min_area_rect
from labeling.masks import mask_rle, polygon_rle
from labeling.metrics.brandname import rle_rect
from labeling.rle_runs import hull_points, rle_counts


def _masks(seed: int, count: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        h, w = (int(v) for v in rng.integers(1, 70, 2))
        out.append(rng.random((h, w)) < rng.uniform(0.0, 1.0))
    out.append(np.ones((40, 30), bool))  # one run wrapping through every column
    out.append(np.zeros((5, 5), bool))
    return out


@pytest.mark.parametrize("seed", [0, 1])
def test_counts_rebuild_the_mask_column_by_column(seed: int) -> None:
    for mask in _masks(seed, 150):
        counts = rle_counts(mask_rle(mask))
        assert (counts >= 0).all()
        rebuilt = np.repeat(np.arange(len(counts)) % 2, counts).astype(bool)
        assert np.array_equal(rebuilt, mask.T.ravel())  # column-major, zeros first
        uncompressed = {"size": list(mask.shape), "counts": counts.tolist()}
        assert np.array_equal(rle_counts(uncompressed), counts)


def test_large_counts_and_negative_differences_decode() -> None:
    mask = np.zeros((480, 640), bool)
    mask[200:201, 0:2] = True  # long zero runs, then a difference that goes down
    mask[0:480, 600:640] = True  # a run of 19,200 px
    rle = mask_rle(mask)
    counts = rle_counts(rle)
    assert counts.sum() == 480 * 640
    assert np.array_equal(np.repeat(np.arange(len(counts)) % 2, counts).astype(bool), mask.T.ravel())
    assert int(counts[1::2].sum()) == int(mask_utils.area(rle))


def test_the_rectangle_from_runs_is_the_rectangle_of_every_pixel_corner() -> None:
    shapes = [mask for mask in _masks(3, 120) if mask.any()]
    shapes.append(
        np.asarray(mask_utils.decode(polygon_rle([[(100, 100), (300, 120), (290, 180), (95, 160)]], 400, 300)), bool)
    )
    for mask in shapes:
        ys, xs = np.nonzero(mask)
        corners = np.concatenate([np.stack([xs + dx, ys + dy], axis=1) for dx in (0, 1) for dy in (0, 1)]).astype(
            np.float64
        )
        expected = min_area_rect(corners)
        found = rle_rect(mask_rle(mask))
        assert found is not None
        assert found.width == pytest.approx(expected.width, abs=1e-9)
        assert found.height == pytest.approx(expected.height, abs=1e-9)
        assert found.angle_deg == pytest.approx(expected.angle_deg, abs=1e-9)
    assert rle_rect(mask_rle(np.zeros((9, 9), bool))) is None
    assert hull_points(mask_rle(np.zeros((9, 9), bool))).shape == (0, 2)
