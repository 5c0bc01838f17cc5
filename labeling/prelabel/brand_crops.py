"""What the factored brand-name model sees: rotated training windows for the upright-text segmenter, and upright
patches of single brand names for the product classifier (numpy and OpenCV only, no torch).

Angles are degrees counter-clockwise from the image's +x axis with the image's y axis pointing up (as
``reading_deg``); images are row-major with y down, so a direction at angle ``r`` is the image vector
``(cos r, -sin r)``. ``np.rot90(image, k)`` turns an image by ``k`` × 90° counter-clockwise, which adds ``90 k`` to
every reading direction in it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from labeling.criteria import meets_brandname_criterion
from labeling.geometry import wrap_angle
from labeling.masks import mask_rotated_rect, polygon_mask

PATCH_W, PATCH_H = 96, 32  # a brand name's upright patch: text left to right, about 3 : 1 with its surroundings
PATCH_MARGIN_W, PATCH_MARGIN_H = 1.15, 1.8  # the patch spans this many times the brand name's length and height
WINDOW_PX = 128  # the segmenter's training windows, network px
CENTRED_SHARE = 0.75  # of windows centred on some brand name (upright or not: the not-upright ones teach "no")


@dataclass(frozen=True)
class BrandInstance:
    """A labelled brand name of a training view: its class (0-based product index), its mask in network pixels
    (``ids == instance`` in :class:`BrandView`), its reading direction (degrees, see module) and whether at
    least half of it is visible."""

    cls: int
    reading_deg: float
    visible: bool


@dataclass(frozen=True)
class BrandView:
    """One training view as the factored model learns from it: grayscale at network scale (``uint8``), an
    instance map at the same scale (``uint8``: 0 background, i + 1 the pixels of ``instances[i]``), and per instance
    its upright colour patches (``uint8`` ``(1 + PATCH_JITTER, PATCH_H, PATCH_W, 3)``: the exact one, then jittered
    ones), cut from the full-resolution view."""

    gray: NDArray[np.uint8]
    ids: NDArray[np.uint8]
    instances: tuple[BrandInstance, ...]
    patches: tuple[NDArray[np.uint8], ...]


def upright(reading_deg: float, k: int) -> bool:
    """Whether a brand name reading at ``reading_deg`` reads within ±45° of the horizontal once the view is turned
    by ``k`` × 90° counter-clockwise (the brand-name paper's rule: "only when its angle between horizontal line
    ranges from -45° to 45°")."""
    return meets_brandname_criterion(reading_deg + 90.0 * k)


def patch_transform(
    centre: tuple[float, float], length: float, height: float, reading_deg: float, jitter: NDArray[np.float64] | None
) -> NDArray[np.float64]:
    """The 2 × 3 affine from patch pixels to view pixels (for ``cv2.warpAffine`` with ``WARP_INVERSE_MAP``) of a
    brand name centred at ``centre`` (view px), ``length`` px along its reading direction and ``height`` px across,
    so that in the patch it reads left to right, upright. ``jitter`` (dx, dy as fractions of the size, scale
    factor, angle in degrees) perturbs it for training."""
    dx = dy = angle = 0.0
    scale = 1.0
    if jitter is not None:
        dx, dy, scale, angle = (float(v) for v in jitter)
    r = math.radians(reading_deg + angle)
    u = np.array([math.cos(r), -math.sin(r)])  # along the text, left to right
    v = np.array([math.sin(r), math.cos(r)])  # across it, top to bottom
    sx = max(length, 4.0) * PATCH_MARGIN_W * scale / PATCH_W
    sy = max(height, 4.0) * PATCH_MARGIN_H * scale / PATCH_H
    a = np.stack([u * sx, v * sy], axis=1)
    c = np.asarray(centre, np.float64) + dx * length * u + dy * height * v
    # OpenCV indexes pixel centres (pixel i spans [i - 0.5, i + 0.5]); ours run along pixel edges
    b = c - a @ np.array([PATCH_W / 2.0 - 0.5, PATCH_H / 2.0 - 0.5]) - 0.5
    return np.concatenate([a, b[:, None]], axis=1)


def upright_patch(colour: NDArray[np.uint8], transform: NDArray[np.float64]) -> NDArray[np.uint8]:
    """The ``(PATCH_H, PATCH_W, 3)`` patch of ``colour`` under ``transform`` (:func:`patch_transform`)."""
    out = cv2.warpAffine(
        colour,
        transform,
        (PATCH_W, PATCH_H),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )
    return np.asarray(out, dtype=np.uint8)


def window(
    view: BrandView, k: int, rng: np.random.Generator, size: int = WINDOW_PX
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """A ``size`` × ``size`` training window of ``view`` turned by ``k`` × 90°: grayscale and its target (1 where
    a brand name at least half visible reads upright in the turned view, 0 elsewhere). Most windows are centred
    near a brand name; the rest anywhere. Views smaller than the window are padded with their edge."""
    gray = np.rot90(view.gray, k)
    ids = np.rot90(view.ids, k)
    wanted = [i + 1 for i, b in enumerate(view.instances) if b.visible and upright(b.reading_deg, k)]
    target = np.isin(ids, wanted).astype(np.uint8)
    h, w = gray.shape
    present = np.unique(ids)
    present = present[present > 0]
    if present.size and rng.random() < CENTRED_SHARE:
        ys, xs = np.nonzero(ids == rng.choice(present))
        pick = int(rng.integers(len(ys)))
        cy, cx = int(ys[pick]) + int(rng.integers(-size // 4, size // 4 + 1)), int(xs[pick])
        cx += int(rng.integers(-size // 4, size // 4 + 1))
    else:
        cy, cx = int(rng.integers(h)), int(rng.integers(w))
    y0 = int(np.clip(cy - size // 2, 0, max(h - size, 0)))
    x0 = int(np.clip(cx - size // 2, 0, max(w - size, 0)))
    crop_gray, crop_target = gray[y0 : y0 + size, x0 : x0 + size], target[y0 : y0 + size, x0 : x0 + size]
    pad = ((0, size - crop_gray.shape[0]), (0, size - crop_gray.shape[1]))
    if any(p for _, p in pad):
        crop_gray = np.pad(crop_gray, pad, mode="edge")
        crop_target = np.pad(crop_target, pad)
    return np.ascontiguousarray(crop_gray), np.ascontiguousarray(crop_target)


def instance_map(masks: Sequence[NDArray[np.bool_]], size: tuple[int, int]) -> NDArray[np.uint8]:
    """``uint8`` map at network ``size`` (width, height): i + 1 where ``masks[i]`` (view px) covers the network
    pixel's centre region most, later masks over earlier ones; at most 255 instances."""
    out = np.zeros((size[1], size[0]), np.uint8)
    for i, mask in enumerate(masks[:255]):
        small = cv2.resize(mask.astype(np.float32), size, interpolation=cv2.INTER_AREA) >= 0.5
        out[small] = i + 1
    return out


@dataclass(frozen=True)
class LabelledBrand:
    """A brand-name label of a view as training reads it: class (0-based product index), polygon parts (view
    px), reading direction (degrees, see module) and whether at least half of it is visible."""

    cls: int
    parts: Sequence[Sequence[Sequence[float]]]
    reading_deg: float
    visible: bool


PATCH_JITTER = 3  # jittered patches per brand name besides the exact one


def brand_view(colour: NDArray[np.uint8], labels: Sequence[LabelledBrand], scale: float, seed: int) -> BrandView:
    """The :class:`BrandView` of an RGB view and its brand-name labels: grayscale and instance map at ``scale``,
    and per brand name its exact upright patch plus :data:`PATCH_JITTER` jittered ones (seeded by ``seed``, so a
    view loaded twice gives the same patches)."""
    height, width = colour.shape[:2]
    size = (max(1, round(width * scale)), max(1, round(height * scale)))
    gray = cv2.cvtColor(np.ascontiguousarray(colour), cv2.COLOR_RGB2GRAY)
    small = np.asarray(cv2.resize(gray, size, interpolation=cv2.INTER_AREA), np.uint8)
    rng = np.random.default_rng(seed)
    masks, instances, patches = [], [], []
    for label in labels:
        mask = polygon_mask(label.parts, width, height)
        rect = mask_rotated_rect(mask)
        if rect is None:
            continue
        masks.append(mask)
        instances.append(BrandInstance(label.cls, label.reading_deg, label.visible))
        along, across = _sides(rect.width, rect.height, rect.angle_deg, label.reading_deg)
        jitters = [None] + [
            np.array([rng.uniform(-0.06, 0.06), rng.uniform(-0.12, 0.12), rng.uniform(0.9, 1.12), rng.uniform(-4, 4)])
            for _ in range(PATCH_JITTER)
        ]
        patches.append(
            np.stack(
                [
                    upright_patch(colour, patch_transform((rect.cx, rect.cy), along, across, label.reading_deg, j))
                    for j in jitters
                ]
            )
        )
    return BrandView(small, instance_map(masks, size), tuple(instances), tuple(patches))


def _sides(long_px: float, short_px: float, long_deg: float, reading_deg: float) -> tuple[float, float]:
    """(length along the reading direction, height across it) of a rectangle whose long side lies at
    ``long_deg``: the long side unless the text reads across it (a short, tall brand name)."""
    off = abs(wrap_angle(reading_deg - long_deg))
    return (long_px, short_px) if off <= 45.0 else (short_px, long_px)
