"""Evaluate predictions against a dataset's accepted labels: Table II, NimbRo F1 and COCO AP.

Predictions are either
- a COCO results file, ``[{image_id, category_id, segmentation, score}]``, image ids the view ids (or, for results
  made against a COCO export, that file's image ids: pass the file as ``categories``), the segmentation as polygons
  or as RLE with counts a string (compressed) or a list (uncompressed), in the view's pixels (origin top-left),
  with the export's category ids (``GET /api/v1/exports/categories``; fixed per kind and product id, see
  ``labeling.formats.model.CATEGORY_KIND_STRIDE``). Results made against an older export are read with that
  export's categories: pass its manifest (``export.json``, the export folder or zip) or a COCO file of it;
- or a folder of 21-class brand-name maps at :func:`~labeling.formats.model.prediction_map_path`
  (``<scene>/<index:04d>.png``; pixel = the product's 1-based catalog position, 0 background), whose 8-connected
  areas are the predicted brand names. A view without its map is reported and counted as a miss.

Ground truth: every accepted label; for brand names, every one at least half visible whatever its angle (the
±45° rotation-variant criterion selects *training* labels, the benchmark counts all visible brand names).
"""

from __future__ import annotations

import json
import logging
import zipfile
from collections import defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from PIL import Image
from sqlalchemy.orm import Session

from labeling.criteria import is_visible_brandname
from labeling.formats.coco import VIEW_ID_KEY, coco_document
from labeling.formats.model import KINDS, Category, ExportView, categories_for, prediction_map_path
from labeling.masks import RLE, mask_rle, polygon_rle
from labeling.metrics.brandname import Instance, SubsetRow, ViewCase, table2
from labeling.metrics.coco_ap import SegmentationError, coco_ap_by_kind, compressed_segmentation
from labeling.metrics.nimbro import F1, CrossValidated, SegCase, box_f1, cross_validate, pixel_f1
from labeling.splits import kfold_by_scene
from labeling.vocabulary import LabelKind, LabelStatus
from server.services.errors import InvalidInput
from server.services.exports import ExportRequest, catalog_entries, collect_views

log = logging.getLogger(__name__)
MISSING_SHOWN = 5  # how many missing prediction maps a message names


@dataclass(frozen=True)
class Prediction:
    kind: str
    product: str | None
    rle: RLE  # compressed, counts a str
    score: float


@dataclass(frozen=True)
class LoadedPredictions:
    """Predictions by view id, and the prediction maps a folder lacked (paths relative to it), each a miss."""

    by_view: dict[int, list[Prediction]]
    missing: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class ExportCategories:
    """What a results file's ids mean: the categories, and the slugs a class map's values 1..N stand for."""

    categories: list[Category]
    map_products: list[str]
    image_views: dict[int, int] | None = None
    """A COCO export's image id → view id, when the results were made against that file; else image ids are view
    ids."""


@dataclass(frozen=True)
class SegmentationResult:
    """Table II rows, and the views whose prediction map was missing (counted as misses)."""

    rows: list[SubsetRow]
    views: int
    missing: list[str] = field(default_factory=list)


def missing_message(missing: list[str]) -> str:
    """One line: how many views had no prediction map, and the first few of them."""
    shown = ", ".join(missing[:MISSING_SHOWN]) + (", …" if len(missing) > MISSING_SHOWN else "")
    return f"{len(missing)} view(s) without a prediction map, counted as misses: {shown}"


def current_categories(session: Session) -> ExportCategories:
    entries = catalog_entries(session)
    return ExportCategories(categories_for(entries), [slug for _, slug in entries])


def _manifest_doc(path: Path) -> Any:
    try:
        if path.is_dir():
            return json.loads((path / "export.json").read_text())
        if path.suffix == ".zip":
            with zipfile.ZipFile(path) as archive:
                return json.loads(archive.read("export.json"))
        return json.loads(path.read_text())
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InvalidInput("categories", f"{path}: no readable export manifest or COCO file ({exc})") from None


def read_categories(path: Path) -> ExportCategories:
    """The categories of an export: its manifest (``export.json``, or the export's folder or zip) or one of its
    COCO files. Each entry needs an ``id`` ≥ 1 and a ``name`` ``kind`` or ``kind/product``."""
    doc = _manifest_doc(path)
    if not isinstance(doc, dict) or not isinstance(doc.get("categories"), list):
        raise InvalidInput("categories", f"{path}: has no 'categories' list")
    out: list[Category] = []
    for i, raw in enumerate(doc["categories"]):
        where = f"categories[{i}]"
        if not isinstance(raw, dict):
            raise InvalidInput(where, "must be an object with 'id' and 'name'")
        cid, name = raw.get("id"), raw.get("name")
        if isinstance(cid, bool) or not isinstance(cid, int) or cid < 1:
            raise InvalidInput(f"{where}.id", f"must be an integer ≥ 1, got {cid!r}")
        if not isinstance(name, str) or not name:
            raise InvalidInput(f"{where}.name", "must be 'kind' or 'kind/product'")
        kind, _, product = name.partition("/")
        if kind not in KINDS:
            raise InvalidInput(f"{where}.name", f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
        out.append(Category(cid, kind, product or None))
    if len({c.id for c in out}) != len(out):
        raise InvalidInput("categories", f"{path}: category ids repeat")
    products = doc.get("products")
    if isinstance(products, list) and all(isinstance(p, str) for p in products):
        map_products = list(products)
    else:  # a COCO file: its product categories in the order they are listed
        map_products = list(dict.fromkeys(c.product for c in out if c.product))
    return ExportCategories(out, map_products, _image_views(doc, path))


def _image_views(doc: dict[str, Any], path: Path) -> dict[int, int] | None:
    """A COCO export's image ids → the views they show (:data:`VIEW_ID_KEY`); None for a manifest."""
    images = doc.get("images")
    if not isinstance(images, list):
        return None
    out: dict[int, int] = {}
    for i, image in enumerate(images):
        image_id = image.get("id") if isinstance(image, dict) else None
        view_id = image.get(VIEW_ID_KEY) if isinstance(image, dict) else None
        if not isinstance(image_id, int) or not isinstance(view_id, int):
            raise InvalidInput(
                f"categories.images[{i}]", f"{path}: needs an integer 'id' and '{VIEW_ID_KEY}' (a textpnp COCO export)"
            )
        out[image_id] = view_id
    return out


def _visible_truth(view: ExportView) -> ExportView:
    """The view with the brand names that count on the benchmark: at least half visible, at any angle."""
    labels = tuple(lb for lb in view.labels if lb.kind != "brandname" or is_visible_brandname(lb.visible_fraction))
    return replace(view, labels=labels)


def _views(session: Session, dataset_id: int, kinds: tuple[LabelKind, ...] = ()) -> list[ExportView]:
    request = ExportRequest(
        format="coco",
        dataset_id=dataset_id,
        statuses=(LabelStatus.accepted,),
        kinds=kinds,
        include_failing_brandnames=True,  # the ±45° criterion is for training labels: see _visible_truth
    )
    return [_visible_truth(v) for v in collect_views(session, request)[0]]


def _load_maps(path: Path, views: list[ExportView], products: list[str]) -> LoadedPredictions:
    out: dict[int, list[Prediction]] = defaultdict(list)
    missing: list[str] = []
    for view in views:
        name = prediction_map_path(view.scene, view.index)
        file = path / name
        if not file.is_file():
            missing.append(name)
            continue
        try:
            classes = np.asarray(Image.open(file))
        except OSError as exc:
            raise InvalidInput("pred", f"{file}: not a readable image ({exc})") from None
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
    if missing:
        log.warning("%s (in %s)", missing_message(missing), path)
    return LoadedPredictions(dict(out), missing)


def load_predictions(path: Path, views: list[ExportView], known: ExportCategories) -> LoadedPredictions:
    """Read a COCO results file or a folder of brand-name maps into per-view RLE instances.

    ``known`` says what category ids (results) and class values (maps) stand for.
    """
    if path.is_dir():
        return _load_maps(path, views, known.map_products)
    by_id = {v.id: v for v in views}
    out: dict[int, list[Prediction]] = defaultdict(list)
    try:
        results = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInput("pred", f"{path}: not readable JSON ({exc})") from None
    if not isinstance(results, list):
        raise InvalidInput("pred", f"{path}: a COCO results file is a JSON list")
    categories = {c.id: c for c in known.categories}
    for i, r in enumerate(results):
        if not isinstance(r, dict):
            raise InvalidInput(f"pred[{i}]", "must be an object {image_id, category_id, segmentation, score}")
        image_id = r.get("image_id", -1)
        if known.image_views is not None:
            if image_id not in known.image_views:
                raise InvalidInput(f"pred[{i}].image_id", f"{image_id!r} is not an image of the COCO file given")
            image_id = known.image_views[image_id]
        found = by_id.get(image_id)
        if found is None:
            raise InvalidInput(f"pred[{i}].image_id", f"{r.get('image_id')!r} is not a view of the dataset")
        category = categories.get(r.get("category_id", -1))
        if category is None:
            raise InvalidInput(
                f"pred[{i}].category_id", f"{r.get('category_id')!r} is not one of the export's categories"
            )
        score = r.get("score", 1.0)
        if isinstance(score, bool) or not isinstance(score, int | float):
            raise InvalidInput(f"pred[{i}].score", f"must be a number, got {score!r}")
        try:
            rle = compressed_segmentation(r.get("segmentation"), found.width, found.height, f"pred[{i}].segmentation")
        except SegmentationError as exc:
            raise InvalidInput(exc.field, exc.message) from None
        out[found.id].append(Prediction(category.kind, category.product, rle, float(score)))
    return LoadedPredictions(dict(out))


def _known(session: Session, categories: Path | None) -> ExportCategories:
    return read_categories(categories) if categories is not None else current_categories(session)


def brandname_cases(views: list[ExportView], preds: dict[int, list[Prediction]]) -> list[ViewCase]:
    """Table II's cases: per view, its visible brand names (rasterised polygons) and the predicted ones."""
    cases = []
    for view in views:
        truth = [
            Instance(label.product, polygon_rle(label.parts, view.width, view.height))
            for label in view.labels
            if label.kind == "brandname" and label.product and is_visible_brandname(label.visible_fraction)
        ]
        predicted = [Instance(p.product, p.rle) for p in preds.get(view.id, []) if p.kind == "brandname" and p.product]
        cases.append(ViewCase(view.id, view.scene_id, view.subset or "unknown", truth, predicted))
    return cases


def evaluate_segmentation(
    session: Session, dataset_id: int, pred: Path, categories: Path | None = None
) -> SegmentationResult:
    """Table II of the brand-name paper for the dataset's views against ``pred``; ``categories`` is the export
    (manifest or COCO file) whose category ids the results use, default the current catalog's."""
    views = _views(session, dataset_id, (LabelKind.brandname,))
    if not views:
        raise InvalidInput("dataset", "has no views to evaluate")
    loaded = load_predictions(pred, views, _known(session, categories))
    return SegmentationResult(table2(brandname_cases(views, loaded.by_view)), len(views), loaded.missing)


@dataclass(frozen=True)
class PerceptionScores:
    pixel: dict[str, F1]
    box: dict[str, F1]
    folds: dict[str, CrossValidated]
    missing: list[str] = field(default_factory=list)


def evaluate_perception(
    session: Session,
    dataset_id: int,
    pred: Path,
    kind: LabelKind,
    folds: int = 5,
    seed: int = 0,
    categories: Path | None = None,
) -> PerceptionScores:
    """NimbRo's pixel-level and area-based box F1 of ``kind`` per product, informed and uninformed, with
    ``folds``-fold cross-validation grouped by scene."""
    views = _views(session, dataset_id, (kind,))
    loaded = load_predictions(pred, views, _known(session, categories))
    cases = []
    for view in views:
        truth: dict[str, list[RLE]] = defaultdict(list)
        for label in view.labels:
            truth[label.product or label.kind].append(polygon_rle(label.parts, view.width, view.height))
        guessed: dict[str, list[RLE]] = defaultdict(list)
        for p in loaded.by_view.get(view.id, []):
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
        missing=loaded.missing,
    )


def _merged(groups: dict[str, list[RLE]]) -> dict[str, RLE]:
    import pycocotools.mask as mask_utils

    out = {}
    for cls, rles in groups.items():
        merged = mask_utils.merge(rles) if len(rles) > 1 else rles[0]
        counts = merged["counts"]
        out[cls] = {"size": merged["size"], "counts": counts.decode() if isinstance(counts, bytes) else counts}
    return out


def evaluate_coco(
    session: Session, dataset_id: int, pred: Path, categories: Path | None = None
) -> dict[str, dict[str, dict[str, float]]]:
    """COCO AP, AP50 and AP75 (segm and bbox) of ``pred`` (a results file with polygons or RLE, or a folder of
    brand-name maps) against the dataset's accepted labels, per label kind present in the ground truth:
    ``{"segm": {"brandname": {"AP": …}, …}, "bbox": …}``. Results are scored by what their category means
    (kind and product), so ids of an older export (``categories``) are mapped onto the current ones."""
    views = _views(session, dataset_id)
    if not views:
        raise InvalidInput("dataset", "has no views to evaluate")
    current = current_categories(session)
    truth = coco_document(views, current.categories)
    image_ids = {image[VIEW_ID_KEY]: image["id"] for image in truth["images"]}
    loaded = load_predictions(pred, views, _known(session, categories))
    ids = {(c.kind, c.product): c.id for c in current.categories}
    results: list[dict[str, Any]] = []
    unknown = 0
    for view_id, found in loaded.by_view.items():
        for p in found:
            cid = ids.get((p.kind, p.product))
            if cid is None:  # a product the catalog no longer holds: no ground truth to score it against
                unknown += 1
                continue
            results.append(
                {"image_id": image_ids[view_id], "category_id": cid, "segmentation": p.rle, "score": p.score}
            )
    if unknown:
        log.warning("%d prediction(s) name products not in the catalog; COCO AP has no category for them", unknown)
    return {t: coco_ap_by_kind(truth, results, t) for t in ("segm", "bbox")}
