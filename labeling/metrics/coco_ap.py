"""COCO AP (segm and bbox) through pycocotools' COCOeval, quietly, overall or per label kind."""

from __future__ import annotations

import contextlib
import copy
import io
from collections.abc import Collection
from typing import Any

import pycocotools.mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

ZERO = {"AP": 0.0, "AP50": 0.0, "AP75": 0.0}


class SegmentationError(ValueError):
    """A result's segmentation that cannot be read; ``field`` names where."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def compressed_segmentation(seg: Any, width: int, height: int, field: str = "segmentation") -> dict[str, Any]:
    """A result's segmentation as the compressed RLE ``{"size": [h, w], "counts": str}`` that ``COCO.loadRes``
    needs (it calls ``mask.area`` on it, which raises TypeError on polygons and on uncompressed RLE).

    Accepts polygons (``[[x1, y1, x2, y2, …], …]`` in pixels, origin top-left) and RLE whose counts are a string
    or bytes (compressed) or a list (uncompressed). Raises ValueError naming ``field``.
    """
    if isinstance(seg, dict):
        size, counts = seg.get("size"), seg.get("counts")
        if not (isinstance(size, list | tuple) and len(size) == 2 and all(isinstance(v, int) for v in size)):
            raise SegmentationError(f"{field}.size", f"must be [height, width], got {size!r}")
        if [int(size[0]), int(size[1])] != [height, width]:
            raise SegmentationError(f"{field}.size", f"{list(size)} differs from the image's [{height}, {width}]")
        if isinstance(counts, list):
            if not all(isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in counts):
                raise SegmentationError(f"{field}.counts", "an uncompressed RLE is a list of run lengths ≥ 0")
            if sum(counts) != height * width:
                raise SegmentationError(f"{field}.counts", f"runs add up to {sum(counts)}, not {height} × {width}")
            rle = mask_utils.frPyObjects({"size": [height, width], "counts": counts}, height, width)
        elif isinstance(counts, str | bytes):
            rle = {"size": [height, width], "counts": counts.encode() if isinstance(counts, str) else counts}
            try:
                mask_utils.area(rle)
            except Exception as exc:  # pycocotools raises bare errors on garbage
                raise SegmentationError(f"{field}.counts", f"not a compressed RLE ({exc})") from None
        else:
            raise SegmentationError(f"{field}.counts", "must be a string (compressed) or a list (uncompressed)")
    elif isinstance(seg, list) and seg:
        for p, flat in enumerate(seg):
            if not isinstance(flat, list) or len(flat) < 6 or len(flat) % 2:
                raise SegmentationError(f"{field}[{p}]", "a polygon needs an even number (≥ 6) of coordinates")
            if not all(isinstance(c, int | float) and not isinstance(c, bool) for c in flat):
                raise SegmentationError(f"{field}[{p}]", "coordinates must be numbers")
        rle = mask_utils.merge(mask_utils.frPyObjects([[float(c) for c in f] for f in seg], height, width))
    else:
        raise SegmentationError(field, "must be a list of polygons or an RLE object")
    counts = rle["counts"]
    return {"size": [height, width], "counts": counts.decode("ascii") if isinstance(counts, bytes) else counts}


def coco_ap(
    ground_truth: dict[str, Any],
    results: list[dict[str, Any]],
    iou_type: str = "segm",
    category_ids: Collection[int] | None = None,
) -> dict[str, float]:
    """AP, AP50 and AP75 of ``results`` (image_id, category_id, segmentation or bbox, score) on the ground-truth
    COCO document, averaged over ``category_ids`` (default: every category of the document; COCOeval leaves out
    categories without ground truth). Segmentations may be polygons or RLE (see
    :func:`compressed_segmentation`). Annotation ids must start at 1 (an id of 0 silently scores AP 0).
    """
    if any(a["id"] < 1 for a in ground_truth["annotations"]):
        raise ValueError("annotation ids must start at 1 (pycocotools scores id 0 as AP 0)")
    if category_ids is not None and not category_ids:
        return dict(ZERO)
    sizes = {img["id"]: (int(img["width"]), int(img["height"])) for img in ground_truth["images"]}
    prepared = []
    for i, r in enumerate(results):
        if category_ids is not None and r.get("category_id") not in category_ids:
            continue
        r = dict(r)
        if "segmentation" in r:
            if r.get("image_id") not in sizes:
                raise ValueError(f"results[{i}].image_id: image {r.get('image_id')!r} is not in the ground truth")
            w, h = sizes[r["image_id"]]
            r["segmentation"] = compressed_segmentation(r["segmentation"], w, h, f"results[{i}].segmentation")
            if iou_type == "segm":
                r.pop("bbox", None)  # with a bbox, loadRes would replace the segmentation by the box's polygon
        prepared.append(r)
    if not prepared:
        return dict(ZERO)
    quiet = io.StringIO()
    with contextlib.redirect_stdout(quiet):
        gt = COCO()
        gt.dataset = copy.deepcopy(ground_truth)
        gt.createIndex()
        dt = gt.loadRes(prepared)
        evaluator = COCOeval(gt, dt, iou_type)
        if category_ids is not None:
            evaluator.params.catIds = sorted(category_ids)
        evaluator.evaluate()
        evaluator.accumulate()
        evaluator.summarize()
    stats = evaluator.stats
    return {"AP": float(stats[0]), "AP50": float(stats[1]), "AP75": float(stats[2])}


def coco_ap_by_kind(
    ground_truth: dict[str, Any], results: list[dict[str, Any]], iou_type: str = "segm"
) -> dict[str, dict[str, float]]:
    """AP per label kind (a category's ``supercategory``: object, brandname, barcode): each kind averages only
    its own categories that have ground truth, and only kinds present in the ground truth are reported, so the
    brand names' AP is not diluted by object categories nobody predicted."""
    kind_of = {c["id"]: c.get("supercategory") or c["name"].split("/", 1)[0] for c in ground_truth["categories"]}
    present: dict[str, set[int]] = {}
    for a in ground_truth["annotations"]:
        present.setdefault(kind_of[a["category_id"]], set()).add(a["category_id"])
    return {kind: coco_ap(ground_truth, results, iou_type, ids) for kind, ids in sorted(present.items())}
