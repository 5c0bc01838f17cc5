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
INTERIOR_PX = 6  # an instance's interior: its mask eroded by this (view px): touching instances' interiors part
EDGE_SPAN_MM = 20.0  # a depth jump between neighbouring pixels of this much or more is edge channel 1
DEPTH_CHANNELS = 3  # relative depth, depth edges, depth known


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


def edge_channel(depth_mm: NDArray[np.uint16]) -> Array:
    """The largest depth jump from each pixel to a 4-neighbour, both with depth, in units of ``EDGE_SPAN_MM``,
    clipped to 1: where objects meet or stand on each other. Full resolution; :func:`object_input` max-pools it,
    so an edge a quarter of a network pixel wide still shows."""
    z = depth_mm.astype(np.float32)
    valid = z > 0
    out = np.zeros(z.shape, np.float32)
    for axis in (0, 1):
        jump = np.abs(np.diff(z, axis=axis)) / EDGE_SPAN_MM
        both = np.logical_and(np.delete(valid, 0, axis=axis), np.delete(valid, -1, axis=axis))
        jump = np.where(both, np.minimum(jump, 1.0), 0.0)
        if axis == 0:
            np.maximum(out[1:], jump, out=out[1:])
            np.maximum(out[:-1], jump, out=out[:-1])
        else:
            np.maximum(out[:, 1:], jump, out=out[:, 1:])
            np.maximum(out[:, :-1], jump, out=out[:, :-1])
    return out


def _max_pool(image: NDArray[np.float32], size: tuple[int, int], scale: float) -> NDArray[np.float32]:
    radius = max(round(0.5 / scale) - 1, 0)
    if radius:
        kernel = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
        image = np.asarray(cv2.dilate(image, kernel), np.float32)
    return _resize(image, size)


def object_input(
    colour: NDArray[np.uint8], depth_mm: NDArray[np.uint16] | None, scale: float, uses_depth: bool
) -> Array:
    """``(3 or 3 + DEPTH_CHANNELS, h, w)`` float32: normalised RGB, plus with ``uses_depth`` the relative depth
    (:func:`depth_channel`), the depth edges (:func:`edge_channel`, max-pooled) and the fraction of each network
    pixel with depth (a camera's holes: dark and shiny surfaces, edges).

    A view without depth fed to a depth model gets all-zero depth channels (the net then relies on colour). A
    net made before the edge and known channels existed reads the first four channels only (``predict_objects``).
    """
    height, width = colour.shape[:2]
    size = net_size(width, height, scale)
    rgb = (_resize(colour, size) / 255.0 - 0.5) / 0.25
    channels: list[NDArray[np.floating]] = [rgb.transpose(2, 0, 1)]
    if uses_depth:
        if depth_mm is None:
            channels.append(np.zeros((DEPTH_CHANNELS, size[1], size[0]), np.float32))
        else:
            channels.append(_resize(depth_channel(depth_mm), size)[None])
            channels.append(_max_pool(edge_channel(depth_mm), size, scale)[None])
            channels.append((_resize((depth_mm > 0).astype(np.float32), size) - 0.5)[None] / 0.5)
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


def interior(masks: list[NDArray[np.bool_]], erode_px: int = INTERIOR_PX) -> NDArray[np.bool_]:
    """The union of each instance mask eroded by a disc of ``erode_px``: where two instances touch, their
    interiors lie ``2 * erode_px`` apart, so the interiors' connected areas tell the instances apart."""
    out: NDArray[np.bool_] | None = None
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * erode_px + 1, 2 * erode_px + 1))
    for mask in masks:
        eroded = cv2.erode(mask.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
        out = eroded if out is None else out | eroded
    if out is None:
        raise ValueError("masks: at least one mask is needed for its shape")
    return out


def object_target(masks: list[NDArray[np.bool_]], shape: tuple[int, int], scale: float) -> Array:
    """``(2, h, w)`` targets of the object net from a view's instance masks: the coverage of their union
    (object vs background) and of their *boundary bands* (the union less the instances' :func:`interior`), which
    run between touching instances and so tell them apart."""
    if not masks:
        empty = coverage(np.zeros(shape, bool), scale)
        return np.stack([empty, empty])
    union = coverage(np.logical_or.reduce(masks), scale)
    return np.stack([union, np.clip(union - coverage(interior(masks), scale), 0.0, 1.0)])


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
