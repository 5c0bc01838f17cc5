"""Automatic labels from the code pass: per instance object, brand-name and barcode masks, BOP-style visible
fractions (visible pixels over the silhouette rendered alone on an enlarged canvas; for brand names also
discounted for the face's tilt away from the camera, :func:`seen_share`), polygons and the criterion."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from labeling.criteria import meets_brandname_criterion
from labeling.geometry import Parts
from labeling.masks import mask_polygon, mask_rotated_rect
from labeling.records import LabelRecord
from labeling.vocabulary import LabelKind
from synth.camera import Camera, Window
from synth.meshes import CODE_BARCODE, CODE_BRAND
from synth.render import SceneRenderer

OCCLUSION_TOLERANCE_MM = 5.0  # a neighbour closer than the object by more than this hides part of it
KINDS = ("object", "brandname", "barcode")


@dataclass(frozen=True)
class AutoLabel:
    kind: str  # object | brandname | barcode
    instance: int
    parts: Parts
    pixels: int
    visible_fraction: float
    angle_deg: float | None
    meets_criterion: bool
    reading_deg: float | None = None  # brand names: degrees in (-180, 180], counter-clockwise from +x, y up


def masks_of(code: NDArray[np.uint8], instance: int) -> dict[str, NDArray[np.bool_]]:
    mine = code[..., 0] == instance
    surface = code[..., 1]
    return {
        "object": mine & (surface > 0),
        "brandname": mine & (surface == CODE_BRAND),
        "barcode": mine & (surface == CODE_BARCODE),
    }


def _touches_border(mask: NDArray[np.bool_]) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def unoccluded(visible: NDArray[np.bool_], depth_mm: NDArray[np.uint16]) -> bool:
    """Whether nothing in front hides part of the instance whose visible mask is ``visible``.

    Anything hiding part of it borders its visible area and lies in front of it: so when every pixel just outside
    the area is farther than the nearest-to-far inside neighbour (less a tolerance for the support it stands on,
    which meets it at equal depth), the instance is whole and rendering it alone would give the same masks.
    """
    kernel = np.ones((3, 3), np.uint8)
    ring = cv2.dilate(visible.astype(np.uint8), kernel).astype(bool) & ~visible
    depth = depth_mm.astype(np.float32)
    depth[depth == 0] = np.inf  # nothing rendered: infinitely far
    inside = np.where(visible, depth, -np.inf).astype(np.float32)
    farthest_inside = cv2.dilate(inside, kernel)
    return not bool(np.any(depth[ring] < farthest_inside[ring] - OCCLUSION_TOLERANCE_MM))


def _pixels(masks: dict[str, NDArray[np.bool_]]) -> dict[str, int]:
    return {kind: int(mask.sum()) for kind, mask in masks.items()}


def annotate(
    renderer: SceneRenderer,
    cam: Camera,
    code: NDArray[np.uint8],
    instances: list[int],
    tolerance_px: float = 1.0,
    depth_mm: NDArray[np.uint16] | None = None,
) -> list[AutoLabel]:
    """Labels of every visible instance in a view (polygons in the view's pixels); brand names failing the
    criterion are kept, flagged. Visible fractions are over the instance's silhouette rendered alone.

    Each instance is worked on in its window (its projected bounding box), not the whole image: its masks
    touch the window's edge only where they touch the image's border. With the view's ``depth_mm``, an instance
    that nothing hides (see :func:`unoccluded`) and the border does not cut is not rendered alone again: its
    visible masks are its full masks.
    """
    seen: dict[int, tuple[Window, dict[str, NDArray[np.bool_]]]] = {}
    full: dict[int, dict[str, int]] = {}
    for instance in instances:
        window = renderer.window(instance, cam)
        if window is None:
            continue
        x0, y0, x1, y1 = window
        visible = masks_of(code[y0:y1, x0:x1], instance)
        if not visible["object"].any():
            continue
        seen[instance] = (window, visible)
        if (
            depth_mm is not None
            and not _touches_border(visible["object"])
            and unoccluded(visible["object"], depth_mm[y0:y1, x0:x1])
        ):
            full[instance] = _pixels(visible)
    alone = renderer.render_alone([i for i in seen if i not in full], cam)
    full.update({i: _pixels(masks_of(crop, i)) for i, crop in alone.items()})
    labels = []
    for instance, ((x0, y0, _, _), visible) in seen.items():
        for kind in KINDS:
            mask = visible[kind]
            pixels = int(mask.sum())
            if pixels == 0:
                continue
            parts = [[(x + x0, y + y0) for x, y in part] for part in mask_polygon(mask, tolerance_px=tolerance_px)]
            if not parts:
                continue
            whole = full[instance][kind]
            fraction = min(1.0, pixels / whole) if whole else 0.0
            if kind == "brandname":
                fraction *= seen_share(renderer.facing_cos(instance, cam))
            rect = mask_rotated_rect(mask) if kind == "brandname" else None
            angle = rect.angle_deg if rect else None
            reading = renderer.reading_deg(instance, cam) if kind == "brandname" else None
            ok = kind != "brandname" or (reading is not None and meets_brandname_criterion(reading, fraction))
            labels.append(AutoLabel(kind, instance, parts, pixels, fraction, angle, ok, reading))
    return labels


def seen_share(facing_cos: float | None) -> float:
    """The share of a brand name's face the camera sees for the tilt alone: ``cos`` of the angle between the
    face's normal and the line of sight (0 edge-on or turned away; 1 for a product without a brand region).

    The brand-name paper labels a brand name "only if ... at least approximately 50% or more of the brandname is
    visible" (Sec. IV-2). A brand name whole in the image but seen almost edge-on — the side face of a box
    leaning in a clutter, a few pixels high — is not half visible to anyone who labels it; the BOP-style fraction
    (visible pixels over the silhouette alone) counts only what other objects hide. A brand name's visible fraction
    is therefore that fraction times this share: what the camera sees of it, against seeing it whole and head-on.
    """
    return 1.0 if facing_cos is None else max(0.0, min(1.0, facing_cos))


def label_records(
    renderer: SceneRenderer, cam: Camera, code: NDArray[np.uint8], instances: list[int], depth_mm: NDArray[np.uint16]
) -> tuple[LabelRecord, ...]:
    """:func:`annotate`'s labels of a rendered view as the records pipelines hand over (polygons in px, visible
    fractions, reading directions): a simulated camera's ground truth."""
    labels = annotate(renderer, cam, code, instances, depth_mm=depth_mm)
    return tuple(
        LabelRecord(LabelKind(lb.kind), lb.instance, lb.parts, lb.visible_fraction, lb.reading_deg) for lb in labels
    )
