"""Table II of the brand-name paper: rotation-variant brand-name segmentation per benchmark subset.

The paper (Sec. VII-A): "Our metrics include image-level average F-scores (2 · precision · recall / (precision +
recall)), brandname-level IoU calculated in pixels, and Δθ (degree) between the predicted and ground-truth rotated
rectangles", and Table II: "Scene: Number of scenes, Vis. BN: Number of visible brandnames, Num.: Number and
percentage of brandnames that have IoU < 0.5."

Per view, ground truth and predictions are brand-name instance masks as COCO RLEs, each with its product. The
ground truth is every *visible* brand name (at least half visible), at whatever angle: the ±45° criterion selects
training labels, while four-rotation inference finds brand names at any angle.
- image-level F-score: per view, the brands predicted present against the brands visible (P, R, F), averaged
  over views (a view with neither counts as F = 1);
- brand-level IoU: each visible ground-truth brand name is matched to a prediction of the same product
  (greedily by IoU, one prediction per brand name); unmatched ones have IoU 0;
- count and share of IoU < 0.5, mean IoU of those ≥ 0.5, and their mean Δθ (degrees, modulo 180°, in [0, 90])
  between the long sides of the predicted and ground-truth rotated rectangles. Both rectangles are fitted the
  same way, by :func:`rle_rect` on the rasterised masks, so an exact prediction has Δθ = 0.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import pycocotools.mask as mask_utils

from labeling.geometry import RotatedRect, delta_theta
from labeling.masks import RLE
from labeling.rle_rects import rle_rects

SUBSET_ORDER = ("single-1", "duplicated-2", "multiple-2", "clutter-3", "clutter-5", "clutter-7")


@dataclass(frozen=True)
class Instance:
    """A brand-name instance: its product's slug and its mask (COCO RLE in the view's pixels)."""

    product: str
    rle: RLE


@dataclass(frozen=True)
class ViewCase:
    view_id: int
    scene_id: int
    subset: str
    truth: Sequence[Instance]
    predicted: Sequence[Instance]


@dataclass
class SubsetRow:
    subset: str
    scenes: int
    f_score: float
    visible: int
    low_iou: int
    low_iou_pct: float
    mean_iou: float | None
    mean_dtheta_deg: float | None
    ious: list[float] = field(default_factory=list, repr=False)


def rle_rect(rle: RLE) -> RotatedRect | None:
    """Rotated rectangle (pixels, origin top-left; long-side angle in degrees counter-clockwise on screen, in
    [-90, 90)) of an RLE mask's pixel squares, fitted from its runs without decoding the mask
    (:func:`labeling.rle_rects.rle_rects`); None for an empty mask. Table II fits ground truth and predictions with
    this one fit, many at a time."""
    return rle_rects([rle])[0]


def _f_score(truth: set[str], predicted: set[str]) -> float:
    if not truth and not predicted:
        return 1.0
    tp = len(truth & predicted)
    if tp == 0:
        return 0.0
    precision, recall = tp / len(predicted), tp / len(truth)
    return 2 * precision * recall / (precision + recall)


Match = tuple[float, Instance | None, Instance | None]  # IoU, and the (truth, prediction) pair when IoU ≥ 0.5


def _matches(case: ViewCase) -> list[Match]:
    """Each ground-truth brand name's IoU with the prediction it is matched to (greedily by IoU, same product)."""
    out: list[Match] = []
    for product in sorted({t.product for t in case.truth}):
        truth = [t for t in case.truth if t.product == product]
        preds = [p for p in case.predicted if p.product == product]
        if not preds:
            out.extend((0.0, None, None) for _ in truth)
            continue
        ious = np.asarray(mask_utils.iou([p.rle for p in preds], [t.rle for t in truth], [0] * len(truth)))
        ious = ious.reshape(len(preds), len(truth))
        used_p: set[int] = set()
        used_t: set[int] = set()
        for flat in np.argsort(-ious, axis=None):
            pi, ti = divmod(int(flat), len(truth))
            if pi in used_p or ti in used_t or ious[pi, ti] <= 0:
                continue
            used_p.add(pi)
            used_t.add(ti)
            iou = float(ious[pi, ti])
            out.append((iou, truth[ti], preds[pi]) if iou >= 0.5 else (iou, None, None))
        out.extend((0.0, None, None) for ti in range(len(truth)) if ti not in used_t)
    return out


def _with_dtheta(per_case: list[list[Match]]) -> list[list[tuple[float, float | None]]]:
    """(IoU, Δθ) per match; Δθ is reported for IoU ≥ 0.5 only, both rectangles fitted in one batch."""
    pairs = [(t, p) for ms in per_case for _, t, p in ms if t is not None and p is not None]
    rects = iter(rle_rects([i.rle for pair in pairs for i in pair]))
    out = []
    for ms in per_case:
        row: list[tuple[float, float | None]] = []
        for iou, t, p in ms:
            dtheta = None
            if t is not None and p is not None:
                t_rect, p_rect = next(rects), next(rects)
                dtheta = delta_theta(t_rect.angle_deg, p_rect.angle_deg) if t_rect and p_rect else None
            row.append((iou, dtheta))
        out.append(row)
    return out


def match_view(case: ViewCase) -> list[tuple[float, float | None]]:
    """(IoU, Δθ) per ground-truth brand name; Δθ is None when unmatched or IoU < 0.5."""
    return _with_dtheta([_matches(case)])[0]


def table2(cases: Iterable[ViewCase]) -> list[SubsetRow]:
    """One row per subset present (in the paper's order, others after), plus an ``all`` row."""
    listed = list(cases)
    matched = _with_dtheta([_matches(case) for case in listed])
    groups: dict[str, list[tuple[ViewCase, list[tuple[float, float | None]]]]] = {}
    for case, ms in zip(listed, matched, strict=True):
        groups.setdefault(case.subset, []).append((case, ms))
    order = [s for s in SUBSET_ORDER if s in groups] + sorted(s for s in groups if s not in SUBSET_ORDER)
    rows = [_row(name, groups[name]) for name in order]
    if len(rows) > 1:
        rows.append(_row("all", [c for name in order for c in groups[name]]))
    return rows


def _row(name: str, matched: list[tuple[ViewCase, list[tuple[float, float | None]]]]) -> SubsetRow:
    cases = [c for c, _ in matched]
    f_scores = [_f_score({t.product for t in c.truth}, {p.product for p in c.predicted}) for c in cases]
    matches = [m for _, ms in matched for m in ms]
    ious = [iou for iou, _ in matches]
    good = [(iou, d) for iou, d in matches if iou >= 0.5]
    dthetas = [d for _, d in good if d is not None]
    low = sum(1 for iou in ious if iou < 0.5)
    return SubsetRow(
        subset=name,
        scenes=len({c.scene_id for c in cases}),
        f_score=float(np.mean(f_scores)) if f_scores else 0.0,
        visible=len(ious),
        low_iou=low,
        low_iou_pct=100.0 * low / len(ious) if ious else 0.0,
        mean_iou=float(np.mean([iou for iou, _ in good])) if good else None,
        mean_dtheta_deg=float(np.mean(dthetas)) if dthetas else None,
        ious=ious,
    )


def _fmt(value: float | None, spec: str) -> str:
    return "–" if value is None else format(value, spec)


def format_table2(rows: list[SubsetRow]) -> str:
    """The paper's layout: Benchmark | Scene | F-score | Vis. BN | IoU < 0.5 Num. (%) | IoU ≥ 0.5 Ave. IoU | Δθ."""
    header = (
        f"{'Benchmark':<14}{'Scene':>6}{'F-score':>9}{'Vis. BN':>9}"
        f"{'IoU<0.5 Num. (%)':>19}{'Ave. IoU':>10}{'Δθ (°)':>8}"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        low = f"{r.low_iou} ({r.low_iou_pct:.0f}%)"
        lines.append(
            f"{r.subset:<14}{r.scenes:>6}{r.f_score:>9.2f}{r.visible:>9}{low:>19}"
            f"{_fmt(r.mean_iou, '.2f'):>10}{_fmt(r.mean_dtheta_deg, '.2f'):>8}"
        )
    return "\n".join(lines)


def table2_json(rows: list[SubsetRow]) -> str:
    return json.dumps([{k: v for k, v in asdict(r).items() if k != "ious"} for r in rows], indent=2)


def table2_csv(rows: list[SubsetRow]) -> str:
    head = "subset,scenes,f_score,visible_brandnames,iou_lt_05,iou_lt_05_pct,mean_iou_ge_05,mean_dtheta_deg"
    lines = [head]
    for r in rows:
        lines.append(
            f"{r.subset},{r.scenes},{r.f_score:.4f},{r.visible},{r.low_iou},{r.low_iou_pct:.2f},"
            f"{'' if r.mean_iou is None else f'{r.mean_iou:.4f}'},"
            f"{'' if r.mean_dtheta_deg is None else f'{r.mean_dtheta_deg:.3f}'}"
        )
    return "\n".join(lines) + "\n"
