from __future__ import annotations

import pytest

from labeling.masks import polygon_rle
from labeling.metrics.nimbro import SegCase, box_f1, cross_validate, pixel_f1
from labeling.splits import kfold_by_scene

W, H = 100, 100


def rect(x0: float, y0: float, x1: float, y1: float) -> dict[str, object]:
    return polygon_rle([[(x0, y0), (x1, y0), (x1, y1), (x0, y1)]], W, H)


def test_pixel_and_box_f1_of_known_overlap() -> None:
    case = SegCase(1, 1, frozenset({"a"}), {"a": rect(0, 0, 10, 10)}, {"a": rect(5, 0, 15, 10)})
    f = pixel_f1([case], informed=False)
    assert (f.precision, f.recall, f.f1) == pytest.approx((0.5, 0.5, 0.5))
    assert box_f1([case], informed=False).f1 == pytest.approx(0.5)


def test_informed_drops_classes_not_in_the_bin() -> None:
    case = SegCase(
        1, 1, frozenset({"a"}), {"a": rect(0, 0, 10, 10)}, {"a": rect(0, 0, 10, 10), "b": rect(50, 50, 60, 60)}
    )
    assert pixel_f1([case], informed=False).precision == pytest.approx(0.5)
    assert pixel_f1([case], informed=True).f1 == pytest.approx(1.0)
    assert box_f1([case], informed=True).f1 == pytest.approx(1.0)


def test_cross_validation_folds_are_by_scene() -> None:
    cases = [
        SegCase(i, i % 5, frozenset({"a"}), {"a": rect(0, 0, 10, 10)}, {"a": rect(0, 0, 10, 10 if i % 5 else 5)})
        for i in range(10)
    ]
    folds = kfold_by_scene({c.scene_id for c in cases}, 5, seed=1)
    cv = cross_validate(cases, folds, "pixel", informed=False)
    assert len(cv.folds) == 5
    assert sorted(cv.folds)[-1] == pytest.approx(1.0) and min(cv.folds) == pytest.approx(2 / 3)
    assert cv.mean == pytest.approx((4 + 2 / 3) / 5)
