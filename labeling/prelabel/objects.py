"""Object pre-labelling: predict an object mask per view, keep one connected area per object.

The logits are upsampled bilinearly to the view's full resolution before thresholding at 0 (probability 0.5),
which puts the outline between network pixels (4 view pixels apart at scale 0.25) instead of on their staircase.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import torch
from numpy.typing import NDArray

from labeling.prelabel.inputs import object_input
from labeling.prelabel.nets import UNet, for_inference
from labeling.prelabel.training import bf16_available

MIN_AREA_FRACTION = 0.002  # areas under 0.2% of the view are noise, not objects


@dataclass(frozen=True)
class ViewImages:
    colour: NDArray[np.uint8]
    depth_mm: NDArray[np.uint16] | None = None
    objects: int | None = None  # how many objects the scene holds, when known
    inputs: NDArray[np.float32] | None = None  # the net's input, when already prepared (e.g. in a loader thread)


@dataclass(frozen=True)
class ObjectMask:
    """One predicted object: a full-resolution mask and its mean probability (the draft's score)."""

    mask: NDArray[np.bool_]
    score: float


def logits(net: UNet, inputs: Sequence[NDArray[np.float32]]) -> NDArray[np.float32]:
    """Object logits ``(N, h, w)`` at network resolution for a batch of same-sized inputs."""
    x = torch.from_numpy(np.stack(inputs))
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16_available()):
        out = for_inference(net)(x).float()
    return np.ascontiguousarray(out[:, 0].numpy())


def instances(logit: NDArray[np.float32], size: tuple[int, int], objects: int | None) -> list[ObjectMask]:
    """Connected areas where the logit upsampled to ``size`` = (width, height) is > 0 (probability > 0.5): the
    largest ``objects`` of them (all when unknown), largest first."""
    full = cv2.resize(logit, size, interpolation=cv2.INTER_LINEAR)  # half-pixel centres, as the coverage target
    fg = (full > 0).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if count <= 1:
        return []
    min_area = MIN_AREA_FRACTION * full.size
    order = [1 + int(i) for i in np.argsort(-stats[1:, cv2.CC_STAT_AREA])]
    keep = [c for c in order if stats[c, cv2.CC_STAT_AREA] >= min_area]
    if objects is not None:
        keep = keep[: max(objects, 1)] or order[:1]
    out = []
    for c in keep:
        mask = labels == c
        score = float(np.mean(1.0 / (1.0 + np.exp(-full[mask]))))
        out.append(ObjectMask(mask, score))
    return out


def predict_objects(net: UNet, views: Sequence[ViewImages], batch_size: int = 32) -> list[list[ObjectMask]]:
    """Object masks per view (the paper keeps the largest connected area per object)."""
    config = net.config
    results: list[list[ObjectMask]] = []
    net.eval()
    for start in range(0, len(views), batch_size):
        chunk = views[start : start + batch_size]
        by_size: dict[tuple[int, int], list[int]] = {}
        for i, v in enumerate(chunk):
            by_size.setdefault((v.colour.shape[1], v.colour.shape[0]), []).append(i)
        found: dict[int, list[ObjectMask]] = {}
        for size, members in by_size.items():
            inputs = [
                v.inputs
                if v.inputs is not None
                else object_input(v.colour, v.depth_mm, config.scale, config.uses_depth)
                for v in (chunk[i] for i in members)
            ]
            batch = logits(net, inputs)
            for k, i in enumerate(members):
                found[i] = instances(batch[k], size, chunk[i].objects)
        results.extend(found[i] for i in range(len(chunk)))
    return results
