"""Object instances from the FCN's two maps: touching objects split by their boundary band, and split further
towards the scene's known object count only where the seeds really fall apart."""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from labeling.masks import iou
from labeling.prelabel.objects import SEED_LOGIT, instances

H, W = 120, 160  # network pixels; the view is 4× that
SIZE = (4 * W, 4 * H)


def _maps(boxes: list[tuple[int, int, int, int]], seam_logit: float) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Object logits +8 over the ``boxes`` (x0, y0, x1, y1, network px), -8 elsewhere; band logits -8 inside
    each box, +8 on its outermost two pixels, except where two boxes touch: there the seam between them reads
    ``seam_logit`` (a weakly predicted band)."""
    logit = np.full((H, W), -8.0, np.float32)
    band = np.full((H, W), -8.0, np.float32)
    for x0, y0, x1, y1 in boxes:
        logit[y0:y1, x0:x1] = 8.0
        band[y0:y1, x0:x1] = 8.0
        band[y0 + 2 : y1 - 2, x0 + 2 : x1 - 2] = -8.0
    for (_, ay0, ax1, ay1), (bx0, _, _, _) in itertools.pairwise(boxes):
        if ax1 == bx0:  # side by side: the seam is the two bands where they meet
            band[ay0 + 2 : ay1 - 2, ax1 - 2 : bx0 + 2] = seam_logit
    return logit, band


def _truth(box: tuple[int, int, int, int]) -> NDArray[np.bool_]:
    x0, y0, x1, y1 = box
    mask = np.zeros((4 * H, 4 * W), bool)
    mask[4 * y0 : 4 * y1, 4 * x0 : 4 * x1] = True
    return mask


def test_touching_objects_with_a_clear_band_are_two_instances() -> None:
    boxes = [(20, 30, 70, 90), (70, 30, 120, 90)]
    logit, band = _maps(boxes, 8.0)
    found = instances(logit, SIZE, None, band)
    assert len(found) == 2
    for box in boxes:
        assert max(iou(f.mask, _truth(box)) for f in found) > 0.9


def test_a_weak_band_splits_only_when_the_scene_holds_more_objects() -> None:
    boxes = [(20, 30, 70, 90), (70, 30, 120, 90)]
    logit, band = _maps(boxes, SEED_LOGIT - 0.5)  # under the seed level: the default seeds join across it
    assert len(instances(logit, SIZE, None, band)) == 1  # object count unknown: nothing to split towards
    found = instances(logit, SIZE, 2, band)
    assert len(found) == 2
    for box in boxes:
        assert max(iou(f.mask, _truth(box)) for f in found) > 0.9


def test_known_count_never_splits_past_it_nor_loses_a_small_object() -> None:
    boxes = [(20, 30, 70, 90), (70, 30, 120, 90)]
    logit, band = _maps(boxes, SEED_LOGIT - 0.5)
    small = (135, 10, 147, 22)  # a small object apart from the pair
    logit[small[1] : small[3], small[0] : small[2]] = 8.0
    band[small[1] : small[3], small[0] : small[2]] = 8.0
    band[small[1] + 2 : small[3] - 2, small[0] + 2 : small[2] - 2] = -8.0
    two = instances(logit, SIZE, 2, band)  # the pair and the small one already make two
    assert len(two) == 2
    assert max(iou(f.mask, _truth(small)) for f in two) > 0.8
    three = instances(logit, SIZE, 3, band)
    assert len(three) == 3
    for box in [*boxes, small]:
        assert max(iou(f.mask, _truth(box)) for f in three) > 0.8
