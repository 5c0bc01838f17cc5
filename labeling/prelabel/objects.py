"""Object pre-labelling: predict an object mask per view, keep one connected area per object.

The logits are upsampled bilinearly to the view's full resolution before thresholding at 0 (probability 0.5),
which puts the outline between network pixels (4 view pixels apart at scale 0.25) instead of on their staircase.

A net with a second output map also predicts each instance's *boundary band* (the ``inputs.INTERIOR_PX`` of
its mask along its outline): in a view of several objects, touching objects make one connected object area, but
a band runs between them. Where the band is surely absent (logit under ``SEED_LOGIT``), eroded by
``SEED_ERODE_PX`` so that a gap in a predicted band does not join two objects, the connected areas seed the
instances; the seeds then grow back over the object area by rising band level (a watershed in ``LEVELS`` steps:
the surest interior first, the band last, where the seeds meet), and object areas no seed reaches are instances
of their own. Where the scene's object count is known (the catalog holds it) and the view shows fewer seeds, the
largest seeds are split further by stricter seed rules (a lower band logit, a wider erosion: ``STRICTER``, in
turn), each only where it really falls apart into seed-sized parts, until the count is reached: touching
look-alikes whose band the net predicts only weakly part, and a seed that does not fall apart stays whole.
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
MIN_SEED_FRACTION = 0.0005  # interior areas under 0.05% of the view seed nothing
SEED_LOGIT = -3.0  # boundary-band probability under 5%: sure interior (set on development scenes)
SEED_ERODE_PX = 4
LEVELS = (-2.0, -1.0, 0.0, 1.0, 2.0, float("inf"))  # boundary-band logits the seeds grow up to, in turn
GROW_STEPS = 40  # seeds grow at most this many pixels over the object area per level
# stricter seed rules tried in turn (band logit lowered by, erosion widened by, grid px) where a view shows fewer
# seeds than its scene's objects
# (set on scenes of another seed than the bench's test scenes)
STRICTER: tuple[tuple[float, int], ...] = tuple((-float(k), k) for k in range(1, 8))
WORK_SCALE = 0.5  # instances are split on a grid of half the view's resolution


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


def all_logits(net: UNet, inputs: Sequence[NDArray[np.float32]]) -> NDArray[np.float32]:
    """Every output map's logits ``(N, C, h, w)`` at network resolution for a batch of same-sized inputs."""
    x = torch.from_numpy(np.stack(inputs))
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16_available()):
        out = for_inference(net)(x).float()
    return np.ascontiguousarray(out.numpy())


def logits(net: UNet, inputs: Sequence[NDArray[np.float32]]) -> NDArray[np.float32]:
    """Object logits ``(N, h, w)`` at network resolution for a batch of same-sized inputs."""
    return np.ascontiguousarray(all_logits(net, inputs)[:, 0])


def _grown(seeds: NDArray[np.int32], area: NDArray[np.bool_], steps: int = GROW_STEPS) -> NDArray[np.int32]:
    """``seeds`` (0 = none) grown pixel by pixel over ``area``, each pixel taking the label that reaches it first."""
    labels = seeds.astype(np.float32)  # exact for fewer than 2**24 seeds
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(steps):
        near = cv2.dilate(labels, kernel)
        reached = area & (labels == 0) & (near > 0)
        if not reached.any():
            break
        labels[reached] = near[reached]
    return labels.astype(np.int32)


def _seeds(fg: NDArray[np.bool_], band: NDArray[np.float32], logit: float, erode_px: int) -> NDArray[np.int32]:
    """Connected areas (0 = none) of ``fg`` where the band logit is under ``logit``, eroded by ``erode_px``,
    less those under ``MIN_SEED_FRACTION`` of the grid."""
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * erode_px + 1, 2 * erode_px + 1))
    sure = cv2.erode((fg & (band < logit)).astype(np.uint8), kernel)
    _, seeds, stats, _ = cv2.connectedComponentsWithStats(sure, connectivity=8)
    small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < MIN_SEED_FRACTION * fg.size)
    labels = np.asarray(seeds, np.int32)
    labels[np.isin(labels, small[small > 0])] = 0
    return labels


def _refined(
    seeds: NDArray[np.int32], fg: NDArray[np.bool_], band: NDArray[np.float32], erode_px: int, objects: int
) -> NDArray[np.int32]:
    """``seeds`` with the largest seeds that split under stricter seed rules (``STRICTER``) replaced by their
    parts, largest first, while there are fewer seeds than the scene's ``objects``. A seed that does not fall
    apart into parts of seed size stays whole, so a small object's seed is never lost to a stricter rule."""
    labels = seeds.copy()
    for logit_step, erode_step in STRICTER:
        count = len(np.unique(labels[labels > 0]))
        if count >= objects:
            break
        strict = _seeds(fg, band, SEED_LOGIT + logit_step, erode_px + erode_step)
        ids, sizes = np.unique(labels[labels > 0], return_counts=True)
        next_id = int(labels.max()) + 1
        for i in ids[np.argsort(-sizes, kind="stable")]:
            inside = labels == i
            parts = np.unique(strict[inside & (strict > 0)])
            if parts.size < 2:
                continue
            labels[inside] = 0
            for part in parts:
                labels[inside & (strict == part)] = next_id
                next_id += 1
            count += parts.size - 1
            if count >= objects:
                break
    return labels


def _split(
    fg: NDArray[np.bool_], band: NDArray[np.float32], erode_px: int, objects: int | None = None
) -> NDArray[np.int32]:
    """Seeds where the band is surely absent, eroded (split further towards ``objects`` seeds when the scene's
    object count is known: :func:`_refined`), grown back over ``fg`` by rising band level."""
    labels = _seeds(fg, band, SEED_LOGIT, erode_px)
    if objects is not None and objects > 1:
        labels = _refined(labels, fg, band, erode_px, objects)
    for level in LEVELS:
        labels = _grown(labels, fg & (band < level))
    return labels


def _areas(
    full: NDArray[np.float32],
    logit: NDArray[np.float32],
    band_logit: NDArray[np.float32] | None,
    objects: int | None = None,
) -> NDArray[np.int32]:
    """A label image of the instance areas at full resolution (0 background): the object areas of ``full``, or,
    with ``band_logit``, those split by the boundary band, on a grid of ``WORK_SCALE`` of the view's (a quarter
    of the pixels to grow over), taken back to full resolution and grown over what that grid missed."""
    fg = full > 0
    _, areas = cv2.connectedComponents(fg.astype(np.uint8), connectivity=8)
    if band_logit is None:
        return np.asarray(areas, np.int32)
    height, width = full.shape
    work = (max(1, round(width * WORK_SCALE)), max(1, round(height * WORK_SCALE)))
    small_fg = cv2.resize(logit, work, interpolation=cv2.INTER_LINEAR) > 0
    small_band = np.asarray(cv2.resize(band_logit, work, interpolation=cv2.INTER_LINEAR), np.float32)
    small = _split(small_fg, small_band, max(1, round(SEED_ERODE_PX * WORK_SCALE)), objects)
    back = cv2.resize(small.astype(np.float32), (width, height), interpolation=cv2.INTER_NEAREST)
    labels = np.where(fg, back, 0).astype(np.int32)
    labels = _grown(labels, fg, steps=round(2 / WORK_SCALE))
    unseeded = fg & (labels == 0)  # object areas without a seed: instances of their own
    labels[unseeded] = np.asarray(areas, np.int32)[unseeded] + int(small.max()) + 1
    return labels


def instances(
    logit: NDArray[np.float32],
    size: tuple[int, int],
    objects: int | None,
    band_logit: NDArray[np.float32] | None = None,
) -> list[ObjectMask]:
    """Connected areas where the logit upsampled to ``size`` = (width, height) is > 0 (probability > 0.5): the
    largest ``objects`` of them (all when unknown), largest first. With ``band_logit`` (the boundary-band map)
    and more than one object, the areas are split into instances (see the module's doc)."""
    # bilinear with half-pixel centres, as the coverage target
    full = np.asarray(cv2.resize(logit, size, interpolation=cv2.INTER_LINEAR), np.float32)
    labels = _areas(full, logit, band_logit if objects != 1 else None, objects)
    ids, areas = np.unique(labels[labels > 0], return_counts=True)
    if ids.size == 0:
        return []
    order = [int(ids[i]) for i in np.argsort(-areas, kind="stable")]
    big = {int(i) for i, a in zip(ids, areas, strict=True) if a >= MIN_AREA_FRACTION * full.size}
    keep = [c for c in order if c in big]
    if objects is not None:
        keep = keep[: max(objects, 1)] or order[:1]
    prob = 1.0 / (1.0 + np.exp(-full))
    out = []
    for c in keep:
        mask = labels == c
        out.append(ObjectMask(mask, float(np.mean(prob[mask]))))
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
                (
                    v.inputs
                    if v.inputs is not None
                    else object_input(v.colour, v.depth_mm, config.scale, config.uses_depth)
                )[: config.in_channels]  # a net from before the depth edge and known channels reads RGB-D only
                for v in (chunk[i] for i in members)
            ]
            batch = all_logits(net, inputs)
            for k, i in enumerate(members):
                band = batch[k, 1] if batch.shape[1] > 1 else None
                found[i] = instances(batch[k, 0], size, chunk[i].objects, band)
        results.extend(found[i] for i in range(len(chunk)))
    return results
