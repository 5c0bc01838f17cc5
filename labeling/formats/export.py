"""Write an export: images, per-view files, then each split's annotation files, a manifest and listings.

Layouts (what each format's own reader expects):

- coco, labelme, masks, cvat: images once under ``images/<scene>/<index>.<ext>``; COCO files at
  ``annotations/<split>.json`` (``file_name`` relative to ``images/``), CVAT XML at ``<split>.xml`` beside
  ``images/`` (names relative to it), LabelMe JSON beside each image;
- yolo: ``images/<split>/<scene>/<index>.<ext>`` and ``labels/<split>/<scene>/<index>.txt`` (ultralytics swaps
  ``/images/`` for ``/labels/``), ``data.yaml`` (and ``data_foldK.yaml`` for k folds); a view is written once per
  split it is in;
- bop: ``<split>/<scene_id:06d>/{rgb,depth,mask,mask_visib}/…`` per split, ``models/`` and ``camera.json``.

Only the categories the export holds are listed (COCO, CVAT, YOLO), with the catalog's ids.
"""

from __future__ import annotations

import io
import json
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from PIL import Image

from labeling.formats.bop import BopView, ProductModel, bop_view, camera_json, models_files, scene_files
from labeling.formats.coco import coco_bytes
from labeling.formats.labelme import labelme_document
from labeling.formats.model import Category, ExportView, categories_for, held_categories
from labeling.formats.others import cvat_xml, mask_classes, png, semantic_maps, yolo_data_yamls, yolo_lines
from labeling.formats.sinks import Sink

FORMATS = ("coco", "labelme", "masks", "bop", "yolo", "cvat")
PER_SPLIT_IMAGES = ("yolo", "bop")  # formats whose readers find a split's images by folder
ImageLoader = Callable[[ExportView], tuple[bytes, bytes | None]]
Progress = Callable[[int, int], bool | None]


class ExportCancelled(Exception):
    pass


def image_path(fmt: str, view: ExportView, split: str) -> str:
    """Where ``view``'s colour image lies in an export of ``fmt`` (``split`` matters for yolo and bop)."""
    if fmt == "yolo":
        return f"images/{split}/{view.image_name}"
    if fmt == "bop":
        return f"{bop_scene_dir(split, view)}/rgb/{view.index:06d}.{view.colour_ext}"
    return view.image_path


def bop_scene_dir(split: str, view: ExportView) -> str:
    return f"{split}/{view.scene_id:06d}"


def _depth_array(data: bytes | None) -> np.ndarray[Any, Any] | None:
    if data is None:
        return None
    return np.asarray(Image.open(io.BytesIO(data)), dtype=np.uint16)


def write_export(
    fmt: str,
    views: Sequence[ExportView],
    products: list[str],
    sink: Sink,
    load_images: ImageLoader,
    splits: dict[str, set[int]] | None = None,
    progress: Progress | None = None,
    product_ids: Sequence[int] | None = None,
    models: Mapping[str, ProductModel] | None = None,
) -> dict[str, object]:
    """Write ``views`` as ``fmt`` into ``sink``; ``splits`` maps split names to scene ids (default: one 'all').

    ``products`` are the catalog's slugs in catalog order (the masks' class is a product's 1-based position
    there); ``product_ids`` are their database ids, from which the category ids and BOP's object ids derive (see
    ``labeling.formats.model.CATEGORY_KIND_STRIDE``); left out, the products are numbered 1..N in order.
    ``models`` (by slug) are the products' shapes, for BOP's models and silhouettes.

    ``progress(done, total)`` is called per view; returning False cancels the export. Returns the manifest.
    """
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    ids = list(product_ids) if product_ids is not None else list(range(1, len(products) + 1))
    if len(ids) != len(products):
        raise ValueError(f"product_ids: {len(ids)} ids for {len(products)} products")
    catalog = categories_for(list(zip(ids, products, strict=True)))
    categories = held_categories(catalog, views)
    splits = splits or {"all": {v.scene_id for v in views}}
    obj_ids = dict(zip(products, ids, strict=True))
    bop: dict[tuple[str, str], dict[int, BopView]] = defaultdict(dict)
    bop_models: dict[int, ProductModel] = {}
    without_pose = 0
    for i, view in enumerate(views):
        colour, depth = load_images(view)
        member_of = [name for name, scenes in splits.items() if view.scene_id in scenes]
        for split in member_of if fmt in PER_SPLIT_IMAGES else [""]:
            sink.write(image_path(fmt, view, split), colour)
        if fmt == "bop":
            records = bop_view(view, models or {}, obj_ids, _depth_array(depth))
            without_pose += records.without_pose
            for obj in view.objects:
                if models and obj.product in models and obj.product in obj_ids:
                    bop_models[obj_ids[obj.product]] = models[obj.product]
            for split in member_of:
                _write_bop_view(sink, split, view, records, depth)
                bop[(split, bop_scene_dir(split, view))][view.index] = records
            records.masks.clear()  # written: the scene files need the records only, not a mask per object
        else:
            _per_view(fmt, view, products, categories, sink, member_of)
        if progress is not None and progress(i + 1, len(views)) is False:
            raise ExportCancelled
    by_split = {name: [v for v in views if v.scene_id in scenes] for name, scenes in splits.items()}
    for name, members in by_split.items():
        sink.write(f"splits/{name}.txt", "".join(f"{image_path(fmt, v, name)}\n" for v in members).encode())
        _per_split(fmt, name, members, categories, sink)
    manifest: dict[str, object] = {
        "format": fmt,
        "views": len(views),
        "labels": sum(len(v.labels) for v in views),
        "splits": {name: len(members) for name, members in by_split.items()},
        "split_scenes": {name: sorted(scenes) for name, scenes in splits.items()},
        "categories": [{"id": c.id, "name": c.name, "kind": c.kind, "product": c.product} for c in catalog],
        "exported_categories": [c.id for c in categories],
        "products": products,
    }
    if fmt == "yolo":
        for file, data in yolo_data_yamls(categories, {n: len(m) for n, m in by_split.items()}).items():
            sink.write(file, data)
    if fmt == "masks":
        sink.write("masks/classes.json", mask_classes(products))
    if fmt == "bop":
        for (_, folder), scene in bop.items():
            for file, data in scene_files(scene).items():
                sink.write(f"{folder}/{file}", data)
        for file, data in models_files(bop_models).items():
            sink.write(file, data)
        if views:
            sink.write("camera.json", camera_json(views[0]))
        manifest["bop"] = {
            "objects": {str(obj_ids[p]): p for p in products if obj_ids[p] in bop_models},
            "scenes": {f"{v.scene_id:06d}": v.scene for v in views},
            "objects_without_pose": without_pose,
        }
    sink.write("export.json", json.dumps(manifest, indent=2).encode())
    return manifest


def _write_bop_view(sink: Sink, split: str, view: ExportView, records: BopView, depth: bytes | None) -> None:
    folder = bop_scene_dir(split, view)
    if depth is not None:
        sink.write(f"{folder}/depth/{view.index:06d}.png", depth)
    for gt_id, (whole, visible) in enumerate(records.masks):
        name = f"{view.index:06d}_{gt_id:06d}.png"
        sink.write(f"{folder}/mask/{name}", png(whole.astype(np.uint8) * 255))
        sink.write(f"{folder}/mask_visib/{name}", png(visible.astype(np.uint8) * 255))


def _per_view(
    fmt: str, view: ExportView, products: list[str], categories: list[Category], sink: Sink, member_of: list[str]
) -> None:
    if fmt == "labelme":
        image_name = view.image_path.rsplit("/", 1)[-1]
        doc = labelme_document(view, image_name)
        sink.write(f"images/{view.stem}.json", json.dumps(doc, indent=1).encode())
    elif fmt == "masks":
        for path, data in semantic_maps(view, products).items():
            sink.write(path, data)
    elif fmt == "yolo":
        lines = yolo_lines(view, categories).encode()
        for split in member_of:
            sink.write(f"labels/{split}/{view.stem}.txt", lines)


def _per_split(fmt: str, name: str, views: list[ExportView], categories: list[Category], sink: Sink) -> None:
    if fmt == "coco":
        sink.write(f"annotations/{name}.json", coco_bytes(views, categories))
    elif fmt == "cvat":
        sink.write(f"{name}.xml", cvat_xml(views, categories, name))
