from __future__ import annotations

import numpy as np
import pytest

from labeling.geometry import delta_theta, polygon_area
from labeling.masks import (
    iou,
    largest_component,
    mask_polygon,
    mask_rle,
    mask_rotated_rect,
    polygon_mask,
    polygon_rle,
    rle_area,
    rle_bbox,
    rle_mask,
)
from tests.labeling.test_geometry import rect_points


def test_rasterising_agrees_with_pycocotools_area_and_bbox() -> None:
    square = [[(10.0, 10.0), (20.0, 10.0), (20.0, 20.0), (10.0, 20.0)]]
    rle = polygon_rle(square, 40, 30)
    assert rle_area(rle) == 100 == polygon_area(square)
    assert rle_bbox(rle) == [10.0, 10.0, 10.0, 10.0]
    mask = polygon_mask(square, 40, 30)
    assert mask.shape == (30, 40) and mask.sum() == 100 and mask[10:20, 10:20].all()
    assert np.array_equal(rle_mask(mask_rle(mask)), mask)


@pytest.mark.parametrize("angle", [0.0, 17.0, 45.0, -70.0])
def test_mask_to_polygon_round_trip(angle: float) -> None:
    parts = [rect_points(60, 50, 70, 30, angle)]
    mask = polygon_mask(parts, 120, 100)
    exact = mask_polygon(mask, tolerance_px=0.0)
    assert len(exact) == 1
    assert iou(polygon_mask(exact, 120, 100), mask) == 1.0  # outlines pixel edges: rasterises back exactly
    simple = mask_polygon(mask, tolerance_px=1.0)
    assert iou(polygon_mask(simple, 120, 100), mask) > 0.95
    assert len(simple[0]) <= 12
    rect = mask_rotated_rect(mask)
    assert rect is not None and delta_theta(rect.angle_deg, angle) < 3.0


def test_mask_with_hole_becomes_hole_free_parts_covering_the_ring() -> None:
    mask = np.zeros((60, 60), dtype=bool)
    mask[10:50, 10:50] = True
    mask[25:35, 25:35] = False
    parts = mask_polygon(mask, tolerance_px=0.1)
    assert len(parts) >= 2
    again = polygon_mask(parts, 60, 60)
    assert not again[25:35, 25:35].any()
    assert iou(again, mask) > 0.98


def test_separate_blobs_and_largest_component() -> None:
    mask = np.zeros((40, 40), dtype=bool)
    mask[2:6, 2:6] = True
    mask[20:35, 20:35] = True
    assert len(mask_polygon(mask)) == 2
    big = largest_component(mask)
    assert big.sum() == 225 and not big[2:6, 2:6].any()
    assert not largest_component(np.zeros((5, 5), dtype=bool)).any()


def test_iou_of_known_overlap() -> None:
    a = np.zeros((10, 10), dtype=bool)
    b = np.zeros((10, 10), dtype=bool)
    a[0:10, 0:5] = True
    b[0:10, 2:7] = True
    assert iou(a, b) == pytest.approx(30 / 70)
    assert iou(np.zeros((3, 3), bool), np.zeros((3, 3), bool)) == 0.0
