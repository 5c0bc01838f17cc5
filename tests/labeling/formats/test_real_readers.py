"""Our writers read by the formats' own tools on generated geometry: labelme's ``shape_to_mask`` (Pillow) and
pycocotools on polygons of every size, and BOP models as a mesh library reads them."""

from __future__ import annotations

import numpy as np
import pytest

from labeling.formats.coco import coco_document
from labeling.formats.labelme import labelme_document, read_labelme
from labeling.formats.model import ExportLabel, ExportView, categories_for
from labeling.formats.problems import Problems
from labeling.masks import polygon_mask

W, H = 160, 120


def _polygons(seed: int, count: int) -> list[list[tuple[float, float]]]:
    """Star-shaped random polygons (3–12 vertices, radius 3–40 px) with arbitrary float vertices."""
    rng = np.random.default_rng(seed)
    out: list[list[tuple[float, float]]] = []
    while len(out) < count:
        c, r, n = rng.uniform(45, 115, 2), rng.uniform(3, 40), int(rng.integers(3, 13))
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        if np.diff(np.r_[angles, angles[0] + 2 * np.pi]).max() > np.pi:
            continue  # keep the centre inside: a simple polygon
        radii = r * rng.uniform(0.6, 1.0, n)
        pts = [(float(c[0] + q * np.cos(a)), float(c[1] + q * np.sin(a))) for a, q in zip(angles, radii, strict=True)]
        if all(0 <= x <= W and 0 <= y <= H for x, y in pts):
            out.append(pts)
    return out


def test_labelme_shape_to_mask_covers_our_pixels_at_every_size() -> None:
    from labelme.utils import shape_to_mask

    polygons = _polygons(7, 300)
    labels = tuple(ExportLabel(i + 1, "object", None, i + 1, [p]) for i, p in enumerate(polygons))
    doc = labelme_document(ExportView(1, 1, "s", 0, W, H, 100, 100, 80, 60, labels=labels), "x.png")
    rows = []
    for polygon, shape in zip(polygons, doc["shapes"], strict=True):
        ours = polygon_mask([polygon], W, H)
        theirs = shape_to_mask((H, W), shape["points"], shape["shape_type"])
        rows.append((int(ours.sum()), float((ours & theirs).sum() / (ours | theirs).sum())))
    by_size = {
        name: [iou for n, iou in rows if lo <= n < hi]
        for name, lo, hi in (("<100", 0, 100), ("100-1000", 100, 1000), (">=1000", 1000, 10**9))
    }
    assert all(by_size.values())
    assert min(by_size[">=1000"]) >= 0.98
    assert min(by_size["100-1000"]) >= 0.9 and np.median(by_size["100-1000"]) >= 0.97
    assert np.median(by_size["<100"]) >= 0.85


def test_labelme_export_reads_back_exactly_and_an_edited_shape_gives_its_new_points(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json

    polygons = _polygons(8, 40)
    labels = tuple(ExportLabel(i + 1, "object", None, i + 1, [p]) for i, p in enumerate(polygons))
    doc = labelme_document(ExportView(1, 1, "s", 0, W, H, 100, 100, 80, 60, labels=labels), "x.png")
    moved = doc["shapes"][0]["points"]
    moved[0] = [moved[0][0] + 5, moved[0][1]]  # a person drags a vertex 5 px in labelme
    (tmp_path / "x.json").write_text(json.dumps(doc))
    problems = Problems()
    read = read_labelme(tmp_path / "x.json", problems)
    assert read is not None and not problems
    for polygon, shape in zip(polygons[1:], read.shapes[1:], strict=True):
        assert np.abs(np.array(shape.points) - np.array(polygon)).max() <= 1e-9
    edited = read.shapes[0].points
    assert len(edited) == len(doc["shapes"][0]["points"]) and edited[0][0] == pytest.approx(moved[0][0] + 0.5, abs=0.6)


def test_a_labelme_rectangle_reads_as_the_pixels_labelmes_shape_to_mask_fills(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import json

    from labelme.utils import shape_to_mask

    rng = np.random.default_rng(3)
    corners = [rng.uniform(0, [W - 1, H - 1], (2, 2)).tolist() for _ in range(60)]
    corners += [[[10, 10], [19, 19]], [[19.7, 30.2], [3.1, 4.9]]]  # integer corners, and corners given in reverse
    shapes = [{"label": "object", "points": c, "shape_type": "rectangle", "group_id": None} for c in corners]
    doc = {"version": "5.5.0", "shapes": shapes, "imagePath": "x.png", "imageData": None}
    (tmp_path / "x.json").write_text(json.dumps({**doc, "imageWidth": W, "imageHeight": H}))
    problems = Problems()
    read = read_labelme(tmp_path / "x.json", problems)
    assert read is not None and not problems
    for corner, shape in zip(corners, read.shapes, strict=True):
        theirs = shape_to_mask((H, W), corner, "rectangle")
        assert np.array_equal(polygon_mask([shape.points], W, H), theirs), corner
    assert read.shapes[-2].points == [(10, 10), (20, 10), (20, 20), (10, 20)]  # 10 × 10 px, as labelme fills it


def test_coco_area_is_the_rasterised_area_of_the_vertices_as_written() -> None:
    import pycocotools.mask as mask_utils

    polygons = _polygons(9, 400)
    labels = tuple(ExportLabel(i + 1, "object", None, 1, [p]) for i, p in enumerate(polygons))
    doc = coco_document([ExportView(1, 1, "s", 0, W, H, 100, 100, 80, 60, labels=labels)], categories_for([]))
    for ann in doc["annotations"]:
        rle = mask_utils.merge(mask_utils.frPyObjects(ann["segmentation"], H, W))
        assert ann["area"] == int(mask_utils.area(rle)) and ann["bbox"] == mask_utils.toBbox(rle).tolist()
