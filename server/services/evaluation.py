"""Evaluate predictions against a dataset's accepted labels: Table II, NimbRo F1 and COCO AP.

Predictions are a COCO results file (``[{image_id: view id, category_id, segmentation: RLE or polygons,
score}]`` with the export's category ids, see ``GET /api/v1/exports/categories``) or a folder of 21-class
brand-name maps ``<scene>/<index>.png`` (pixel = product's catalog index, 0 background), whose connected
areas are the predicted brand names.
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from PIL import Image
from sqlalchemy.orm import Session

from labeling.formats.coco import coco_document
from labeling.formats.model import ExportView, categories_for
from labeling.geometry import RotatedRect, polygon_rotated_rect
from labeling.masks import RLE, mask_rle, polygon_rle
from labeling.metrics.brandname import Instance, SubsetRow, ViewCase, table2
from labeling.metrics.coco_ap import coco_ap
from labeling.metrics.nimbro import F1, CrossValidated, SegCase, box_f1, cross_validate, pixel_f1
from labeling.splits import kfold_by_scene
from labeling.vocabulary import LabelKind, LabelStatus
from server.services.errors import InvalidInput
from server.services.exports import ExportRequest, catalog_products, collect_views


@dataclass(frozen=True)
class Prediction:
    kind: str
    product: str | None
    rle: RLE
    score: float
    rect: RotatedRect | None = None  # known when the prediction came as a polygon


Predictions = dict[int, list[Prediction]]  # by view id


def _views(session: Session, dataset_id: int, kinds: tuple[LabelKind, ...] = ()) -> list[ExportView]:
    request = ExportRequest(format="coco", dataset_id=dataset_id, statuses=(LabelStatus.accepted,), kinds=kinds)
    return collect_views(session, request)[0]


def load_predictions(path: Path, views: list[ExportView], products: list[str]) -> Predictions:
    """Read a COCO results file or a folder of brand-name maps into per-view RLE instances."""
    by_id = {v.id: v for v in views}
    out: Predictions = defaultdict(list)
    if path.is_dir():
        for view in views:
            file = path / f"{view.stem}.png"
            if not file.is_file():
                continue
            classes = np.asarray(Image.open(file))
            if classes.shape != (view.height, view.width):
                raise InvalidInput(
                    "pred", f"{file}: size {classes.shape[::-1]} differs from the view's {view.width} × {view.height}"
                )
            for value in np.unique(classes):
                if value == 0 or value > len(products):
                    continue
                count, components = cv2.connectedComponents((classes == value).astype(np.uint8), connectivity=8)
                for c in range(1, count):
                    out[view.id].append(Prediction("brandname", products[value - 1], mask_rle(components == c), 1.0))
        return out
    try:
        results = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InvalidInput("pred", f"{path}: not readable JSON ({exc})") from None
    if not isinstance(results, list):
        raise InvalidInput("pred", f"{path}: a COCO results file is a JSON list")
    categories = {c.id: c for c in categories_for(products)}
    for i, r in enumerate(results):
        found = by_id.get(r.get("image_id", -1)) if isinstance(r, dict) else None
        category = categories.get(r.get("category_id", -1)) if isinstance(r, dict) else None
        if found is None or category is None:
            raise InvalidInput(
                f"pred[{i}]", "image_id must be a view of the dataset and category_id an export category"
            )
        seg = r.get("segmentation")
        rect = None
        if isinstance(seg, dict):
            rle = {"size": seg["size"], "counts": seg["counts"]}
        elif isinstance(seg, list):
            parts = [[(float(f[k]), float(f[k + 1])) for k in range(0, len(f), 2)] for f in seg]
            rle = polygon_rle(parts, found.width, found.height)
            rect = polygon_rotated_rect(parts)
        else:
            raise InvalidInput(f"pred[{i}].segmentation", "must be an RLE object or a list of polygons")
        out[found.id].append(Prediction(category.kind, category.product, rle, float(r.get("score", 1.0)), rect))
    return out


def brandname_cases(views: list[ExportView], preds: Predictions) -> list[ViewCase]:
    cases = []
    for view in views:
        truth = [
            Instance(
                label.product, polygon_rle(label.parts, view.width, view.height), polygon_rotated_rect(label.parts)
            )
            for label in view.labels
            if label.kind == "brandname" and label.product
        ]
        predicted = [
            Instance(p.product, p.rle, p.rect) for p in preds.get(view.id, []) if p.kind == "brandname" and p.product
        ]
        cases.append(ViewCase(view.id, view.scene_id, view.subset or "unknown", truth, predicted))
    return cases


def evaluate_segmentation(session: Session, dataset_id: int, pred: Path) -> list[SubsetRow]:
    """Table II of the brand-name paper for the dataset's views against ``pred``."""
    views = _views(session, dataset_id, (LabelKind.brandname,))
    if not views:
        raise InvalidInput("dataset", "has no views to evaluate")
    return table2(brandname_cases(views, load_predictions(pred, views, catalog_products(session))))


@dataclass(frozen=True)
class PerceptionScores:
    pixel: dict[str, F1]
    box: dict[str, F1]
    folds: dict[str, CrossValidated]


def evaluate_perception(
    session: Session, dataset_id: int, pred: Path, kind: LabelKind, folds: int = 5, seed: int = 0
) -> PerceptionScores:
    """NimbRo's pixel-level and area-based box F1 of ``kind`` per product, informed and uninformed, with
    ``folds``-fold cross-validation grouped by scene."""
    views = _views(session, dataset_id, (kind,))
    preds = load_predictions(pred, views, catalog_products(session))
    cases = []
    for view in views:
        truth: dict[str, list[RLE]] = defaultdict(list)
        for label in view.labels:
            truth[label.product or label.kind].append(polygon_rle(label.parts, view.width, view.height))
        guessed: dict[str, list[RLE]] = defaultdict(list)
        for p in preds.get(view.id, []):
            if p.kind == kind.value:
                guessed[p.product or p.kind].append(p.rle)
        present = frozenset(o.product for o in view.objects) | frozenset(truth)
        cases.append(SegCase(view.id, view.scene_id, present, _merged(truth), _merged(guessed)))
    split = kfold_by_scene({c.scene_id for c in cases}, min(folds, len({c.scene_id for c in cases})), seed)
    return PerceptionScores(
        pixel={m: pixel_f1(cases, m == "informed") for m in ("uninformed", "informed")},
        box={m: box_f1(cases, m == "informed") for m in ("uninformed", "informed")},
        folds={
            f"{score} {m}": cross_validate(cases, split, score, m == "informed")
            for score in ("pixel", "box")
            for m in ("uninformed", "informed")
        },
    )


def _merged(groups: dict[str, list[RLE]]) -> dict[str, RLE]:
    import pycocotools.mask as mask_utils

    out = {}
    for cls, rles in groups.items():
        merged = mask_utils.merge(rles) if len(rles) > 1 else rles[0]
        counts = merged["counts"]
        out[cls] = {"size": merged["size"], "counts": counts.decode() if isinstance(counts, bytes) else counts}
    return out


def evaluate_coco(session: Session, dataset_id: int, pred: Path) -> dict[str, dict[str, float]]:
    """COCO AP (segm and bbox) of a results file against the dataset's accepted labels."""
    views = _views(session, dataset_id)
    products = catalog_products(session)
    truth = coco_document(views, categories_for(products))
    try:
        results: list[dict[str, Any]] = json.loads(pred.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InvalidInput("pred", f"{pred}: not readable JSON ({exc})") from None
    return {t: coco_ap(truth, results, t) for t in ("segm", "bbox")}
