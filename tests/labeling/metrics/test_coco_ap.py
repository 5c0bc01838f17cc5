"""COCO AP through pycocotools: results as polygons or RLE of any kind, and AP per label kind."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from labeling.formats.coco import coco_document
from labeling.formats.model import ExportLabel, ExportView, categories_for
from labeling.masks import polygon_mask, polygon_rle
from labeling.metrics.coco_ap import SegmentationError, coco_ap, coco_ap_by_kind, compressed_segmentation

W, H = 64, 48
CATALOG = [(1, "aurora"), (2, "borealis")]
OBJ = [(4.0, 4.0), (30.0, 4.0), (30.0, 30.0), (4.0, 30.0)]
BRAND = [(8.0, 10.0), (26.0, 10.0), (26.0, 16.0), (8.0, 16.0)]
OBJ2 = [(36.0, 6.0), (60.0, 6.0), (60.0, 40.0), (36.0, 40.0)]
BRAND2 = [(40.0, 20.0), (58.0, 20.0), (58.0, 26.0), (40.0, 26.0)]


def _truth() -> dict[str, Any]:
    labels = (
        ExportLabel(1, "object", "aurora", 1, [OBJ]),
        ExportLabel(2, "brandname", "aurora", 1, [BRAND]),
        ExportLabel(3, "object", "borealis", 2, [OBJ2]),
        ExportLabel(4, "brandname", "borealis", 2, [BRAND2]),
    )
    view = ExportView(1, 1, "s1", 0, W, H, 60.0, 60.0, 32.0, 24.0, labels=labels)
    return coco_document([view], categories_for(CATALOG))


def _flat(part: list[tuple[float, float]]) -> list[float]:
    return [c for p in part for c in p]


def _cat(doc: dict[str, Any], name: str) -> int:
    return int(next(c["id"] for c in doc["categories"] if c["name"] == name))


def test_polygon_and_uncompressed_rle_results_are_accepted() -> None:
    """pycocotools' loadRes calls mask.area on every segmentation: polygons and list counts raised TypeError."""
    doc = _truth()
    # an uncompressed RLE: column-major run lengths, starting with background
    flat = polygon_mask([BRAND2], W, H).T.reshape(-1).astype(np.int8)
    runs = np.diff(np.r_[0, np.flatnonzero(np.diff(flat)) + 1, flat.size]).tolist()
    assert sum(runs) == W * H and flat[0] == 0
    results = [
        {"image_id": 1, "category_id": _cat(doc, "brandname/aurora"), "segmentation": [_flat(BRAND)], "score": 0.9},
        {
            "image_id": 1,
            "category_id": _cat(doc, "brandname/borealis"),
            "segmentation": {"size": [H, W], "counts": runs},
            "score": 0.8,
        },
    ]
    by_kind = coco_ap_by_kind(doc, results)
    assert by_kind["brandname"]["AP"] == pytest.approx(1.0)
    compressed = polygon_rle([BRAND2], W, H)
    bytes_counts = {"size": [H, W], "counts": compressed["counts"].encode()}
    assert compressed_segmentation(bytes_counts, W, H) == compressed
    assert compressed_segmentation({"size": [H, W], "counts": runs}, W, H) == compressed


def test_ap_per_kind_scores_only_that_kinds_categories() -> None:
    """Brand names predicted perfectly, objects not at all: brandname AP 1, object AP 0, not a mean of both."""
    doc = _truth()
    results = [
        {"image_id": 1, "category_id": _cat(doc, f"brandname/{p}"), "segmentation": [_flat(part)], "score": 1.0}
        for p, part in (("aurora", BRAND), ("borealis", BRAND2))
    ]
    overall = coco_ap(doc, results)["AP"]
    by_kind = coco_ap_by_kind(doc, results)
    assert set(by_kind) == {"object", "brandname"}  # no barcode ground truth: not reported
    assert by_kind["brandname"]["AP"] == pytest.approx(1.0)
    assert by_kind["object"]["AP"] == pytest.approx(0.0)
    assert overall == pytest.approx(0.5)  # what one mean over every category gives
    boxes = coco_ap_by_kind(doc, results, "bbox")
    assert boxes["brandname"]["AP"] == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("seg", "field"),
    [
        ({"size": [H, W + 1], "counts": "x"}, "r.size"),
        ({"size": [H, W], "counts": [1, 2]}, "r.counts"),
        ({"size": [H, W], "counts": 7}, "r.counts"),
        ([[1.0, 2.0, 3.0]], "r[0]"),
        ("nope", "r"),
    ],
)
def test_bad_segmentations_name_the_field(seg: object, field: str) -> None:
    with pytest.raises(SegmentationError) as info:
        compressed_segmentation(seg, W, H, "r")
    assert info.value.field == field
