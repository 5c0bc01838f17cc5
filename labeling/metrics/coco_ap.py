"""COCO AP (segm and bbox) through pycocotools' COCOeval, quietly."""

from __future__ import annotations

import contextlib
import copy
import io
from typing import Any

from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval


def coco_ap(ground_truth: dict[str, Any], results: list[dict[str, Any]], iou_type: str = "segm") -> dict[str, float]:
    """AP, AP50 and AP75 of ``results`` (image_id, category_id, segmentation RLE or bbox, score) on the
    ground-truth COCO document. Annotation ids must start at 1 (an id of 0 silently scores AP 0)."""
    if any(a["id"] < 1 for a in ground_truth["annotations"]):
        raise ValueError("annotation ids must start at 1 (pycocotools scores id 0 as AP 0)")
    if not results:
        return {"AP": 0.0, "AP50": 0.0, "AP75": 0.0}
    quiet = io.StringIO()
    with contextlib.redirect_stdout(quiet):
        gt = COCO()
        gt.dataset = copy.deepcopy(ground_truth)
        gt.createIndex()
        dt = gt.loadRes(copy.deepcopy(results))
        evaluator = COCOeval(gt, dt, iou_type)
        evaluator.evaluate()
        evaluator.accumulate()
        evaluator.summarize()
    stats = evaluator.stats
    return {"AP": float(stats[0]), "AP50": float(stats[1]), "AP75": float(stats[2])}
