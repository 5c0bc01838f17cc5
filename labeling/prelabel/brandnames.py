"""The rotation-variant brand-name segmenter's inference (brand-name paper, Sec. III-B).

The net is trained on upright brand names only (reading within ±45° of the image horizontal), so a brand name
fires in the one or two of the four 90° rotations that bring it near upright. Each rotation's prediction is
rotated back; every connected area of one class is a candidate; where candidates of the same product overlap
(a brand name near ±45° shows in two rotations) the larger is kept. What remains is the affordance map: brand-name
masks with their rotated rectangle (long-side angle in the original image).

The combination depends on the set of the four rotated predictions only, so a view rotated by 90° yields exactly
the same masks rotated.

The rotation a brand name fired in also gives its reading direction (the paper's pose is directed): in that
rotation the text reads within ±45° of the horizontal, so its reading there is the long side's angle taken in
[-90°, 90°), and turning back by the rotation gives the reading in the view.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray

from labeling.criteria import wrap_reading
from labeling.geometry import RotatedRect, wrap_angle
from labeling.masks import mask_rotated_rect
from labeling.prelabel.brand_crops import patch_transform, upright_patch
from labeling.prelabel.brand_training import patch_tensor
from labeling.prelabel.inputs import gray_input
from labeling.prelabel.nets import BrandModel, Net, UNet, for_inference
from labeling.prelabel.training import bf16_available

MIN_AREA_PX = 30  # smaller areas are speckle, not a ≥ 1.5 cm brand name
UPRIGHT_THRESHOLD = 0.5  # the factored model's "upright brand name" probability a pixel needs


@dataclass(frozen=True)
class BrandMask:
    """One segmented brand name: output class (1-based into ``config.classes``), its product, mask, score, rect,
    the rotation ``k`` (× 90° counter-clockwise) it fired in, and its reading direction (degrees in (-180, 180],
    counter-clockwise from the image's +x axis, y up)."""

    cls: int
    product: str
    mask: NDArray[np.bool_]
    score: float
    rect: RotatedRect
    rotation: int
    reading_deg: float


def reading_from_rotation(long_side_deg: float, k: int) -> float:
    """The reading direction of a brand name whose long side lies at ``long_side_deg`` in the view and which the
    net found in the view turned by ``k`` × 90° counter-clockwise: there it reads along its long side, left to
    right (the net is trained on brand names reading within ±45°), i.e. at ``wrap_angle(long + 90k)``; turned
    back, ``- 90k``. Degrees, counter-clockwise, y up."""
    return wrap_reading(wrap_angle(long_side_deg + 90.0 * k) - 90.0 * k)


def _probabilities(net: UNet, gray_inputs: Sequence[NDArray[np.float32]], size: tuple[int, int]) -> NDArray[np.float32]:
    x = torch.from_numpy(np.stack(gray_inputs))
    with torch.inference_mode():
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16_available()):
            logits = for_inference(net)(x).float()
        full = F.interpolate(logits, size=(size[1], size[0]), mode="bilinear", align_corners=False)
        return np.asarray(torch.softmax(full, dim=1).numpy(), dtype=np.float32)


def rotation_predictions(net: UNet, colour: NDArray[np.uint8]) -> list[NDArray[np.float32]]:
    """Class probabilities ``(K + 1, H, W)`` for each of the 4 rotations, rotated back into the view's frame.

    Rotation ``k`` turns the view by ``k`` × 90° counter-clockwise (``np.rot90``) before the net sees it.
    """
    rotated = [np.ascontiguousarray(np.rot90(colour, k)) for k in range(4)]
    out: list[NDArray[np.float32]] = [np.empty(0, np.float32)] * 4
    for ks in ((0, 2), (1, 3)):  # same shape, one batch
        size = (rotated[ks[0]].shape[1], rotated[ks[0]].shape[0])
        probs = _probabilities(net, [gray_input(rotated[k], net.config.scale) for k in ks], size)
        for k, p in zip(ks, probs, strict=True):
            out[k] = np.ascontiguousarray(np.rot90(p, -k, axes=(1, 2)))
    return out


Candidate = tuple[int, NDArray[np.bool_], float, int]  # class, mask, score, rotation


def _candidates(prob: NDArray[np.float32], classes: tuple[str, ...], k: int) -> list[Candidate]:
    best = prob.argmax(axis=0)
    found = []
    for cls in np.unique(best):
        if cls == 0:
            continue
        count, components, stats, _ = cv2.connectedComponentsWithStats((best == cls).astype(np.uint8), connectivity=8)
        for c in range(1, count):
            if stats[c, cv2.CC_STAT_AREA] >= MIN_AREA_PX and int(cls) <= len(classes):
                mask = components == c
                found.append((int(cls), mask, float(prob[cls][mask].mean()), k))
    return found


def _upright_probabilities(model: BrandModel, colour: NDArray[np.uint8]) -> list[NDArray[np.float32]]:
    """The factored model's "upright brand name" probability ``(H, W)`` for each of the 4 rotations, rotated back
    into the view's frame (rotation ``k`` as in :func:`rotation_predictions`)."""
    rotated = [np.ascontiguousarray(np.rot90(colour, k)) for k in range(4)]
    out: list[NDArray[np.float32]] = [np.empty(0, np.float32)] * 4
    for ks in ((0, 2), (1, 3)):
        size = (rotated[ks[0]].shape[1], rotated[ks[0]].shape[0])
        x = torch.from_numpy(np.stack([gray_input(rotated[k], model.config.scale) for k in ks]))
        with torch.inference_mode():
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16_available()):
                logits = for_inference(model.segmenter)(x).float()
            full = torch.sigmoid(F.interpolate(logits, size=(size[1], size[0]), mode="bilinear", align_corners=False))
        for k, p in zip(ks, full[:, 0].numpy(), strict=True):
            out[k] = np.ascontiguousarray(np.rot90(p, -k))
    return out


def _segment_factored(model: BrandModel, colour: NDArray[np.uint8]) -> list[BrandMask]:
    """Upright brand names in each rotation, the larger kept where rotations overlap, each named by the classifier
    from its upright patch (read in the direction the rotation it fired in gives)."""
    found: list[tuple[NDArray[np.bool_], float, int]] = []
    for k, prob in enumerate(_upright_probabilities(model, colour)):
        count, components, stats, _ = cv2.connectedComponentsWithStats(
            (prob >= UPRIGHT_THRESHOLD).astype(np.uint8), connectivity=8
        )
        for c in range(1, count):
            if stats[c, cv2.CC_STAT_AREA] >= MIN_AREA_PX:
                mask = components == c
                found.append((mask, float(prob[mask].mean()), k))
    found.sort(key=lambda f: (-int(f[0].sum()), -f[1], f[2]))
    kept: list[tuple[NDArray[np.bool_], float, int, RotatedRect, float]] = []
    for mask, score, k in found:
        if any(np.logical_and(mask, other[0]).any() for other in kept):
            continue
        rect = mask_rotated_rect(mask)
        if rect is not None:
            kept.append((mask, score, k, rect, reading_from_rotation(rect.angle_deg, k)))
    if not kept:
        return []
    patches = np.stack(
        [
            upright_patch(colour, patch_transform((rect.cx, rect.cy), rect.width, rect.height, reading, None))
            for _, _, _, rect, reading in kept
        ]
    )
    with torch.inference_mode():
        probs = torch.softmax(for_inference(model.classifier)(patch_tensor(patches)).float(), dim=1).numpy()
    classes = model.config.classes
    out = []
    for (mask, score, k, rect, reading), p in zip(kept, probs, strict=True):
        cls = int(p.argmax())
        out.append(BrandMask(cls + 1, classes[cls], mask, score * float(p[cls]), rect, k, reading))
    return out


def segment_brandnames(net: Net, colour: NDArray[np.uint8]) -> list[BrandMask]:
    """Brand-name masks of an RGB view by 4-rotation inference, larger mask kept where rotations overlap."""
    if isinstance(net, BrandModel):
        return _segment_factored(net, colour)
    classes = net.config.classes
    candidates = [c for k, prob in enumerate(rotation_predictions(net, colour)) for c in _candidates(prob, classes, k)]
    candidates.sort(key=lambda c: (-int(c[1].sum()), c[0], -c[2], c[3]))
    kept: list[Candidate] = []
    for cls, mask, score, k in candidates:
        if any(k_cls == cls and np.logical_and(mask, k_mask).any() for k_cls, k_mask, _, _ in kept):
            continue
        kept.append((cls, mask, score, k))
    out = []
    for cls, mask, score, k in kept:
        rect = mask_rotated_rect(mask)
        if rect is not None:
            reading = reading_from_rotation(rect.angle_deg, k)
            out.append(BrandMask(cls, classes[cls - 1], mask, score, rect, k, reading))
    return out


def class_map(masks: Sequence[BrandMask], shape: tuple[int, int], catalog_index: dict[str, int]) -> NDArray[np.uint8]:
    """A ``uint8`` map of the view (0 background, else the product's 1-based catalog index), as `eval` reads."""
    out = np.zeros(shape, np.uint8)
    for m in sorted(masks, key=lambda m: -int(m.mask.sum())):  # smaller masks drawn last stay visible
        out[m.mask] = catalog_index[m.product]
    return out
