"""COCO instance segmentation: write (polygons, iscrowd 0, ids from 1) and read (polygons and RLE).

Vertices are rounded to :data:`DECIMALS` first and areas and boxes are pycocotools' own (RLE area, ``toBbox``) of
the polygon *as written*, so pycocotools' rasterised area of every annotation equals its ``area``.
``file_name`` is relative to the export's ``images/`` folder, the sibling of the ``annotations/`` folder the file
lies in (the COCO layout datumaro and detectron2 expect).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from labeling.formats.attributes import ReadAttributes, label_attributes, read_attributes
from labeling.formats.model import Category, ExportView
from labeling.formats.problems import Problems, read_json
from labeling.geometry import Parts
from labeling.masks import mask_polygon, polygon_rle, rle_area, rle_bbox, rle_mask

DECIMALS = 3
"""Vertices are written to 0.001 px: finer than any labelling tool places them, and the file stays small."""


VIEW_ID_KEY = "textpnp:view_id"
"""The view an image of a COCO export shows (its id in the catalog)."""


def rounded(parts: Parts) -> Parts:
    """``parts`` with every coordinate rounded to :data:`DECIMALS`, as a COCO file holds them."""
    return [[(round(x, DECIMALS), round(y, DECIMALS)) for x, y in part] for part in parts]


def coco_document(views: Iterable[ExportView], categories: list[Category]) -> dict[str, Any]:
    """A COCO instances document of ``views``, listing ``categories`` (each label's category must be there).

    Image and annotation ids run from 1 within the document, as COCO's tools expect; each image also names the
    view it shows (:data:`VIEW_ID_KEY`), so that a results file made against this document (its image ids) can be
    scored by ``textpnp eval … --categories THIS_FILE``.
    """
    by_name = {(c.kind, c.product): c.id for c in categories}
    images: list[dict[str, Any]] = []
    annotations: list[dict[str, Any]] = []
    for view in views:
        image_id = len(images) + 1
        images.append(
            {
                "id": image_id,
                "file_name": view.image_name,
                "width": view.width,
                "height": view.height,
                VIEW_ID_KEY: view.id,
            }
        )
        for label in view.labels:
            parts = rounded(label.parts)  # round first: area and bbox describe the polygon as written
            rle = polygon_rle(parts, view.width, view.height)
            annotations.append(
                {
                    "id": len(annotations) + 1,
                    "image_id": image_id,
                    "category_id": by_name[(label.kind, label.product)],
                    "segmentation": [[c for p in part for c in p] for part in parts],
                    "area": rle_area(rle),
                    "bbox": rle_bbox(rle),
                    "iscrowd": 0,
                    "attributes": {
                        "instance": label.instance,
                        "status": label.status,
                        "source": label.source,
                        **label_attributes(label),
                    },
                }
            )
    return {
        "info": {"description": "textpnp export", "version": "1.0"},
        "licenses": [],
        "images": images,
        "annotations": annotations,
        "categories": [{"id": c.id, "name": c.name, "supercategory": c.kind} for c in categories],
    }


def coco_bytes(views: Iterable[ExportView], categories: list[Category]) -> bytes:
    return json.dumps(coco_document(views, categories), separators=(",", ":")).encode()


@dataclass(frozen=True)
class CocoAnnotation:
    image_id: int
    category: str
    parts: Parts
    instance: int | None
    field: str
    attributes: ReadAttributes


@dataclass(frozen=True)
class CocoImage:
    id: int
    file_name: str
    width: int
    height: int


@dataclass(frozen=True)
class CocoFile:
    images: list[CocoImage]
    annotations: list[CocoAnnotation]


def _int(value: Any, field: str, problems: Problems, minimum: int = 0) -> int | None:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        problems.add(field, f"must be an integer ≥ {minimum}, got {value!r}")
        return None
    return value


def read_coco(path: Path, problems: Problems) -> CocoFile | None:
    """Read a COCO instances file; problems (with file and field) go to ``problems``."""
    where = str(path)
    doc = read_json(path, problems)
    if doc is None:
        return None
    if not isinstance(doc, dict) or not all(
        isinstance(doc.get(k), list) for k in ("images", "annotations", "categories")
    ):
        problems.add(where, "needs lists 'images', 'annotations' and 'categories'")
        return None
    categories: dict[int, str] = {}
    for i, cat in enumerate(doc["categories"]):
        f = f"{where}: categories[{i}]"
        if not isinstance(cat, dict) or not isinstance(cat.get("name"), str):
            problems.add(f, "needs a 'name'")
            continue
        cid = _int(cat.get("id"), f"{f}.id", problems, 1)
        if cid is not None:
            categories[cid] = cat["name"]
    images: dict[int, CocoImage] = {}
    for i, img in enumerate(doc["images"]):
        f = f"{where}: images[{i}]"
        if not isinstance(img, dict) or not isinstance(img.get("file_name"), str):
            problems.add(f, "needs a 'file_name'")
            continue
        iid = _int(img.get("id"), f"{f}.id", problems)
        w = _int(img.get("width"), f"{f}.width", problems, 1)
        h = _int(img.get("height"), f"{f}.height", problems, 1)
        if iid is not None and w and h:
            images[iid] = CocoImage(iid, img["file_name"], w, h)
    annotations: list[CocoAnnotation] = []
    for i, ann in enumerate(doc["annotations"]):
        f = f"{where}: annotations[{i}]"
        if not isinstance(ann, dict):
            problems.add(f, "must be an object")
            continue
        image = images.get(ann.get("image_id", -1))
        if image is None:
            problems.add(f"{f}.image_id", f"image {ann.get('image_id')!r} is not in 'images'")
            continue
        category = categories.get(ann.get("category_id", -1))
        if category is None:
            problems.add(f"{f}.category_id", f"category {ann.get('category_id')!r} is not in 'categories'")
            continue
        parts = _segmentation(ann.get("segmentation"), image, f"{f}.segmentation", problems)
        if parts:
            raw = ann.get("attributes")
            attributes: dict[str, Any] = raw if isinstance(raw, dict) else {}
            instance = attributes.get("instance")
            read = read_attributes(attributes, f"{f}.attributes", problems)
            annotations.append(CocoAnnotation(image.id, category, parts, instance, f, read))
    return CocoFile(list(images.values()), annotations)


def _segmentation(seg: Any, image: CocoImage, field: str, problems: Problems) -> Parts:
    if isinstance(seg, dict):  # RLE (compressed or not)
        try:
            mask = rle_mask(seg)
        except (KeyError, TypeError, ValueError) as exc:
            problems.add(field, f"not a valid RLE ({exc})")
            return []
        if mask.shape != (image.height, image.width):
            problems.add(field, f"RLE size {list(mask.shape)} differs from the image's [{image.height}, {image.width}]")
            return []
        return mask_polygon(mask, tolerance_px=0.0)
    if not isinstance(seg, list) or not seg:
        problems.add(field, "must be a list of polygons or an RLE object")
        return []
    parts: Parts = []
    for p, flat in enumerate(seg):
        if not isinstance(flat, list) or len(flat) < 6 or len(flat) % 2:
            problems.add(f"{field}[{p}]", "a polygon needs an even number (≥ 6) of coordinates")
            return []
        if not all(isinstance(c, int | float) and not isinstance(c, bool) for c in flat):
            problems.add(f"{field}[{p}]", "coordinates must be numbers")
            return []
        parts.append([(float(flat[k]), float(flat[k + 1])) for k in range(0, len(flat), 2)])
    return parts
