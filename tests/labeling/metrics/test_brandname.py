from __future__ import annotations

import pytest

from labeling.masks import polygon_rle
from labeling.metrics.brandname import Instance, ViewCase, format_table2, table2, table2_csv
from tests.labeling.test_geometry import rect_points

W, H = 200, 150


def inst(product: str, cx: float, cy: float, w: float, h: float, angle: float = 0.0) -> Instance:
    return Instance(product, polygon_rle([rect_points(cx, cy, w, h, angle)], W, H))


def test_known_overlap_and_angle() -> None:
    truth = [inst("a", 100, 75, 80, 20, 0)]
    # same size shifted by 20 px along x: overlap 60 × 20 of union 100 × 20
    shifted = [inst("a", 120, 75, 80, 20, 0)]
    row = table2([ViewCase(1, 1, "single-1", truth, shifted)])[0]
    assert row.ious[0] == pytest.approx(0.6, abs=0.01)
    assert row.low_iou == 0 and row.mean_iou == pytest.approx(0.6, abs=0.01)
    assert row.mean_dtheta_deg == pytest.approx(0.0, abs=0.5)
    rotated = [inst("a", 100, 75, 80, 20, 10)]
    row = table2([ViewCase(1, 1, "single-1", truth, rotated)])[0]
    assert row.mean_dtheta_deg == pytest.approx(10.0, abs=1.5)
    assert row.f_score == 1.0


def test_delta_theta_across_the_90_degree_wrap() -> None:
    truth = [inst("a", 100, 75, 100, 14, 88)]
    pred = [inst("a", 100, 75, 100, 14, -88)]
    row = table2([ViewCase(1, 1, "clutter-3", truth, pred)])[0]
    assert row.mean_dtheta_deg == pytest.approx(4.0, abs=1.5)


def test_empty_prediction() -> None:
    row = table2([ViewCase(1, 1, "single-1", [inst("a", 100, 75, 80, 20)], [])])[0]
    assert (row.visible, row.low_iou, row.low_iou_pct, row.f_score) == (1, 1, 100.0, 0.0)
    assert row.mean_iou is None and row.mean_dtheta_deg is None


def test_duplicates_are_matched_one_to_one() -> None:
    truth = [inst("a", 50, 75, 60, 20), inst("a", 150, 75, 60, 20)]
    one = [inst("a", 52, 75, 60, 20)]
    row = table2([ViewCase(1, 1, "duplicated-2", truth, one)])[0]
    assert row.visible == 2 and row.low_iou == 1
    both = [inst("a", 52, 75, 60, 20), inst("a", 148, 75, 60, 20)]
    assert table2([ViewCase(1, 1, "duplicated-2", truth, both)])[0].low_iou == 0


def test_wrong_product_counts_as_miss_and_lowers_f_score() -> None:
    row = table2([ViewCase(1, 1, "multiple-2", [inst("a", 100, 75, 80, 20)], [inst("b", 100, 75, 80, 20)])])[0]
    assert row.ious == [0.0] and row.f_score == 0.0


def test_rows_per_subset_in_paper_order_with_all() -> None:
    cases = [
        ViewCase(1, 1, "clutter-7", [inst("a", 100, 75, 80, 20)], [inst("a", 100, 75, 80, 20)]),
        ViewCase(2, 2, "single-1", [inst("a", 100, 75, 80, 20)], []),
        ViewCase(3, 2, "single-1", [], []),
    ]
    rows = table2(cases)
    assert [r.subset for r in rows] == ["single-1", "clutter-7", "all"]
    assert rows[0].scenes == 1 and rows[0].f_score == pytest.approx(0.5)
    text = format_table2(rows)
    assert "Benchmark" in text and "single-1" in text and "1 (100%)" in text
    assert table2_csv(rows).splitlines()[0].startswith("subset,scenes,f_score")
