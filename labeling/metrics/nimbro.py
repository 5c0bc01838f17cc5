"""NimbRo Picking's perception scores: pixel-level F1 of segmentation and area-based box F1 of detection.

Per view, ground truth and predictions are per-class masks (class = product). Pixel F1 sums true/false
positive and false negative pixels over all views and classes. Box F1 takes each class's box (around its
mask) and scores intersection area over predicted area (precision) and over true area (recall). *Informed*
drops predictions of classes not in the view's scene (the bin's contents are known); *uninformed* keeps all.
Cross-validation reports each fold's score and their mean and standard deviation.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pycocotools.mask as mask_utils

from labeling.masks import RLE


@dataclass(frozen=True)
class SegCase:
    view_id: int
    scene_id: int
    present: frozenset[str]
    truth: Mapping[str, RLE]
    predicted: Mapping[str, RLE]


@dataclass(frozen=True)
class F1:
    precision: float
    recall: float
    f1: float


def _f1(tp: float, fp: float, fn: float) -> F1:
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return F1(precision, recall, f1)


def _preds(case: SegCase, informed: bool) -> Mapping[str, RLE]:
    return {c: r for c, r in case.predicted.items() if c in case.present} if informed else case.predicted


def pixel_f1(cases: Iterable[SegCase], informed: bool) -> F1:
    tp = fp = fn = 0.0
    for case in cases:
        preds = _preds(case, informed)
        for cls in set(case.truth) | set(preds):
            t, p = case.truth.get(cls), preds.get(cls)
            t_area = float(mask_utils.area(t)) if t else 0.0
            p_area = float(mask_utils.area(p)) if p else 0.0
            inter = float(mask_utils.area(mask_utils.merge([t, p], intersect=True))) if t and p else 0.0
            tp += inter
            fp += p_area - inter
            fn += t_area - inter
    return _f1(tp, fp, fn)


def _box(rle: RLE) -> tuple[float, float, float, float]:
    x, y, w, h = (float(v) for v in mask_utils.toBbox(rle))
    return x, y, x + w, y + h


def box_f1(cases: Iterable[SegCase], informed: bool) -> F1:
    inter_sum = pred_sum = truth_sum = 0.0
    for case in cases:
        preds = _preds(case, informed)
        for cls in set(case.truth) | set(preds):
            t = _box(case.truth[cls]) if cls in case.truth else None
            p = _box(preds[cls]) if cls in preds else None
            t_area = (t[2] - t[0]) * (t[3] - t[1]) if t else 0.0
            p_area = (p[2] - p[0]) * (p[3] - p[1]) if p else 0.0
            inter = 0.0
            if t and p:
                w = min(t[2], p[2]) - max(t[0], p[0])
                h = min(t[3], p[3]) - max(t[1], p[1])
                inter = max(w, 0.0) * max(h, 0.0)
            inter_sum += inter
            pred_sum += p_area
            truth_sum += t_area
    return _f1(inter_sum, pred_sum - inter_sum, truth_sum - inter_sum)


@dataclass(frozen=True)
class CrossValidated:
    folds: list[float]
    mean: float
    std: float


def cross_validate(
    cases: Sequence[SegCase], folds: Mapping[str, set[int]], score: str, informed: bool
) -> CrossValidated:
    """``score`` ('pixel' or 'box') F1 on each fold's validation scenes (``foldN_val`` in ``folds``)."""
    fn = pixel_f1 if score == "pixel" else box_f1
    values = [
        fn([c for c in cases if c.scene_id in scenes], informed).f1
        for name, scenes in sorted(folds.items())
        if name.endswith("_val")
    ]
    return CrossValidated(values, float(np.mean(values)), float(np.std(values)))
