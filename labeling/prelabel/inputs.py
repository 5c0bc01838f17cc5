"""Network inputs and targets from views (numpy and OpenCV only, no torch).

Colour is RGB ``uint8`` ``(H, W, 3)``; depth is ``uint16`` millimetres ``(H, W)`` with 0 where unknown. The
network sees the view at ``scale`` (0.25: 640 × 480 → 160 × 120), channels first.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float32]
DEPTH_SPAN_MM = 100.0  # one unit of the depth channel
DEPTH_CLIP = 3.0


def net_size(width: int, height: int, scale: float) -> tuple[int, int]:
    """(width, height) in network pixels of a view of ``width`` × ``height`` px."""
    return max(1, round(width * scale)), max(1, round(height * scale))


def _resize(image: NDArray[np.generic], size: tuple[int, int]) -> NDArray[np.float32]:
    out = cv2.resize(np.ascontiguousarray(image, dtype=np.float32), size, interpolation=cv2.INTER_AREA)
    return np.asarray(out, dtype=np.float32)


def depth_channel(depth_mm: NDArray[np.uint16]) -> Array:
    """Depth relative to the view's median, in units of 100 mm, clipped to ±3; 0 where depth is unknown.

    Relative, so that the net learns "stands out of its surroundings" rather than a camera height.
    """
    depth = depth_mm.astype(np.float32)
    valid = depth > 0
    if not valid.any():
        return np.zeros(depth.shape, np.float32)
    sample = depth[::4, ::4]  # the median of every 16th pixel: as good, 10× cheaper
    sample = sample[sample > 0]
    median = float(np.median(sample)) if sample.size else float(np.median(depth[valid]))
    return np.where(valid, np.clip((depth - median) / DEPTH_SPAN_MM, -DEPTH_CLIP, DEPTH_CLIP), 0.0).astype(np.float32)


def object_input(
    colour: NDArray[np.uint8], depth_mm: NDArray[np.uint16] | None, scale: float, uses_depth: bool
) -> Array:
    """``(3 or 4, h, w)`` float32: normalised RGB, plus the depth channel when ``uses_depth``.

    A view without depth fed to a depth model gets an all-zero depth channel (the net then relies on colour).
    """
    height, width = colour.shape[:2]
    size = net_size(width, height, scale)
    rgb = (_resize(colour, size) / 255.0 - 0.5) / 0.25
    channels = [rgb.transpose(2, 0, 1)]
    if uses_depth:
        depth = depth_channel(depth_mm) if depth_mm is not None else np.zeros((height, width), np.float32)
        channels.append(_resize(depth, size)[None])
    return np.ascontiguousarray(np.concatenate(channels), dtype=np.float32)


def gray_input(colour: NDArray[np.uint8], scale: float) -> Array:
    """``(1, h, w)`` float32 normalised grayscale (the brand-name net's input)."""
    height, width = colour.shape[:2]
    gray = cv2.cvtColor(np.ascontiguousarray(colour), cv2.COLOR_RGB2GRAY)
    return ((_resize(gray, net_size(width, height, scale)) / 255.0 - 0.5) / 0.25)[None].astype(np.float32)


def coverage(mask: NDArray[np.bool_], scale: float) -> Array:
    """Fraction of each network pixel the full-resolution mask covers: a soft target that keeps sub-pixel edges."""
    height, width = mask.shape
    return _resize(mask.astype(np.float32), net_size(width, height, scale))


def class_target(
    masks: list[tuple[int, NDArray[np.bool_]]], classes: int, shape: tuple[int, int], scale: float
) -> Array:
    """``(classes + 1, h, w)`` class probabilities: map 0 background, map ``c`` the coverage of class ``c``'s masks."""
    height, width = shape
    size = net_size(width, height, scale)
    target = np.zeros((classes + 1, size[1], size[0]), np.float32)
    for cls, mask in masks:
        target[cls] = np.maximum(target[cls], coverage(mask, scale))
    total = target[1:].sum(axis=0)
    over = total > 1.0
    if over.any():
        target[1:, over] /= total[over]
    target[0] = 1.0 - target[1:].sum(axis=0)
    return target
