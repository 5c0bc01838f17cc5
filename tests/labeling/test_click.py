"""Click-to-segment: RGB-D components on rendered views, GrabCut without depth."""

from __future__ import annotations

import cv2
import numpy as np

from labeling.click import grabcut_proposal, propose
from labeling.masks import iou, polygon_mask
from server.services.prelabel_data import decode_colour, decode_depth
from tests.synthetic import Rendered


def _inner_point(mask: np.ndarray) -> tuple[int, int]:
    dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
    y, x = np.unravel_index(int(np.argmax(dist)), dist.shape)
    return int(x), int(y)


def test_click_on_a_rendered_object_outlines_it(single_scenes: Rendered) -> None:
    scores = []
    for scene in single_scenes.scenes:
        for view in scene.views:
            colour, depth = decode_colour(view.colour_png), decode_depth(view.depth_png)
            h, w = depth.shape
            truth = np.zeros((h, w), bool)
            for label in view.labels:
                if label.kind == "object":
                    truth |= polygon_mask(label.parts, w, h)
            if truth.sum() < 800:  # barely in view: nothing sensible to click on
                continue
            k = view.intrinsics
            proposal = propose(colour, depth, (k["fx"], k["fy"], k["cx"], k["cy"]), *_inner_point(truth))
            assert proposal.method == "rgbd"
            scores.append(iou(proposal.mask, truth))
    assert len(scores) >= 20
    assert np.mean(scores) >= 0.85, scores
    assert np.median(scores) >= 0.9


def test_without_depth_grabcut_finds_a_coloured_object() -> None:
    rng = np.random.default_rng(0)
    image = (rng.normal(120, 8, (240, 320, 3))).clip(0, 255).astype(np.uint8)
    truth = np.zeros((240, 320), bool)
    cv2.ellipse(truth.view(np.uint8), (160, 120), (60, 35), 20, 0, 360, 1, -1)
    image[truth] = (200, 40, 50)
    proposal = propose(image, None, (300.0, 300.0, 160.0, 120.0), 160, 120)
    assert proposal.method == "grabcut"
    assert iou(proposal.mask, truth) >= 0.9
    assert not grabcut_proposal(image, 5, 5)[truth].any()  # a click on the background is not the object
