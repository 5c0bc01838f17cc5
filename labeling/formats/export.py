"""Write an export: images once, per-view files, then each split's annotation files, a manifest and listings."""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable, Sequence

from labeling.formats.coco import coco_bytes
from labeling.formats.labelme import labelme_document
from labeling.formats.model import Category, ExportView, categories_for
from labeling.formats.others import bop_scene, cvat_xml, mask_classes, semantic_maps, yolo_data_yaml, yolo_lines
from labeling.formats.sinks import Sink

FORMATS = ("coco", "labelme", "masks", "bop", "yolo", "cvat")
ImageLoader = Callable[[ExportView], tuple[bytes, bytes | None]]
Progress = Callable[[int, int], bool | None]


class ExportCancelled(Exception):
    pass


def write_export(
    fmt: str,
    views: Sequence[ExportView],
    products: list[str],
    sink: Sink,
    load_images: ImageLoader,
    splits: dict[str, set[int]] | None = None,
    progress: Progress | None = None,
    product_ids: Sequence[int] | None = None,
) -> dict[str, object]:
    """Write ``views`` as ``fmt`` into ``sink``; ``splits`` maps split names to scene ids (default: one 'all').

    ``products`` are the catalog's slugs in catalog order (the masks' and BOP's class is a product's 1-based
    position there); ``product_ids`` are their database ids, from which the category ids derive (see
    ``labeling.formats.model.CATEGORY_KIND_STRIDE``); left out, the products are numbered 1..N in order.

    ``progress(done, total)`` is called per view; returning False cancels the export. Returns the manifest.
    """
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    ids = list(product_ids) if product_ids is not None else list(range(1, len(products) + 1))
    if len(ids) != len(products):
        raise ValueError(f"product_ids: {len(ids)} ids for {len(products)} products")
    categories = categories_for(list(zip(ids, products, strict=True)))
    splits = splits or {"all": {v.scene_id for v in views}}
    for i, view in enumerate(views):
        colour, depth = load_images(view)
        sink.write(view.image_path, colour)
        if fmt == "bop" and depth is not None:
            sink.write(view.depth_path, depth)
        _per_view(fmt, view, products, categories, sink)
        if progress is not None and progress(i + 1, len(views)) is False:
            raise ExportCancelled
    by_split = {name: [v for v in views if v.scene_id in scenes] for name, scenes in splits.items()}
    for name, members in by_split.items():
        sink.write(f"splits/{name}.txt", "".join(f"{v.image_path}\n" for v in members).encode())
        _per_split(fmt, name, members, products, categories, sink)
    if fmt == "yolo":
        sink.write("data.yaml", yolo_data_yaml(categories, {n: f"splits/{n}.txt" for n in by_split}))
    if fmt == "masks":
        sink.write("masks/classes.json", mask_classes(products))
    if fmt == "bop":
        scenes: dict[str, list[ExportView]] = defaultdict(list)
        for view in views:
            scenes[view.scene].append(view)
        for scene, members in scenes.items():
            for file, data in bop_scene(members, products).items():
                sink.write(f"scenes/{scene}/{file}", data)
    manifest: dict[str, object] = {
        "format": fmt,
        "views": len(views),
        "labels": sum(len(v.labels) for v in views),
        "splits": {name: len(members) for name, members in by_split.items()},
        "split_scenes": {name: sorted(scenes) for name, scenes in splits.items()},
        "categories": [{"id": c.id, "name": c.name, "kind": c.kind, "product": c.product} for c in categories],
        "products": products,
    }
    sink.write("export.json", json.dumps(manifest, indent=2).encode())
    return manifest


def _per_view(fmt: str, view: ExportView, products: list[str], categories: list[Category], sink: Sink) -> None:
    if fmt == "labelme":
        image_name = view.image_path.rsplit("/", 1)[-1]
        doc = labelme_document(view, image_name)
        sink.write(f"images/{view.stem}.json", json.dumps(doc, indent=1).encode())
    elif fmt == "masks":
        for path, data in semantic_maps(view, products).items():
            sink.write(path, data)
    elif fmt == "yolo":
        sink.write(f"labels/{view.stem}.txt", yolo_lines(view, categories).encode())


def _per_split(
    fmt: str, name: str, views: list[ExportView], products: list[str], categories: list[Category], sink: Sink
) -> None:
    if fmt == "coco":
        sink.write(f"annotations/{name}.json", coco_bytes(views, categories))
    elif fmt == "cvat":
        sink.write(f"annotations/{name}.xml", cvat_xml(views, categories, name))
