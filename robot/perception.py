"""What the cell's perception hands to grasp planning: brand-name and object detections of one view.

Pixel coordinates have their origin at the image's top-left corner and run along pixel edges (pixel (i, j) covers
[j, j+1) × [i, i+1)); angles are degrees, counter-clockwise from the image's +x axis with y up (the project's
convention, see :mod:`labeling.criteria`). Depth is millimetres, aligned to the colour image, 0 where nothing was
measured.

Two perceivers satisfy :class:`Perceiver`:

* :class:`GroundTruthPerceiver` (here): masks rasterised from a view's own label records (a synth render's automatic
  labels or a benchmark view's accepted labels), so grasp quality can be measured apart from perception quality.
* the FCN perceiver, wired by the server layer because ``robot`` never imports torch. It must return, for a view's
  colour image, a :class:`Perception` whose ``brands`` are the 4-rotation brand-name segmenter's masks
  (``labeling.prelabel.brandnames.segment_brandnames``: one :class:`BrandDetection` per kept mask with the product's
  slug, the boolean mask, its rotated rectangle (long side as ``width``, long-side angle in [-90, 90)), the reading
  direction given by the rotation it fired in, and the mean class probability as ``score``) and whose ``objects``
  are the object FCN's masks (largest connected area per object, ``instance`` None, ``product_slug`` where the net
  names one). :func:`brand_detections` converts the segmenter's ``BrandMask`` records (duck-typed) for it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from capture.hardware import Intrinsics
from labeling.criteria import guess_reading_deg, wrap_reading
from labeling.geometry import RotatedRect
from labeling.masks import mask_rotated_rect, polygon_mask
from labeling.records import LabelRecord
from labeling.vocabulary import LabelKind

MIN_BRAND_PX = 30  # as the brand-name segmenter's smallest area (labeling.prelabel.brandnames.MIN_AREA_PX)

Mask = NDArray[np.bool_]


def _checked_mask(mask: NDArray[np.bool_], field_name: str) -> Mask:
    m = np.asarray(mask)
    if m.ndim != 2 or m.dtype != np.bool_:
        raise ValueError(f"{field_name}: expected a 2-D boolean mask, got {m.dtype} of shape {m.shape}")
    return m


@dataclass(frozen=True, eq=False)
class BrandDetection:
    """One brand name seen in a view: the product it names, its mask (H, W), its rotated rectangle (centre px, long
    side ``width`` px, short side ``height`` px, long-side angle in degrees in [-90, 90)), the direction its text
    reads (degrees in (-180, 180], counter-clockwise from the image's +x axis, y up), a confidence in [0, 1] and,
    where ground truth knows it, the object instance it lies on."""

    product_slug: str
    mask: Mask
    rect: RotatedRect
    reading_deg: float
    score: float
    instance: int | None = None

    def __post_init__(self) -> None:
        _checked_mask(self.mask, "mask")
        if not self.product_slug:
            raise ValueError("product_slug: must not be empty")
        if not math.isfinite(self.reading_deg):
            raise ValueError(f"reading_deg: must be finite, got {self.reading_deg}")
        if not 0.0 <= self.score <= 1.0:
            raise ValueError(f"score: a confidence in [0, 1], got {self.score}")


@dataclass(frozen=True, eq=False)
class ObjectDetection:
    """One object seen in a view: its instance (None when perception cannot tell), its product where known, its
    mask (H, W) and a confidence in [0, 1]."""

    instance: int | None
    product_slug: str | None
    mask: Mask
    score: float

    def __post_init__(self) -> None:
        _checked_mask(self.mask, "mask")
        if not 0.0 <= self.score <= 1.0:
            raise ValueError(f"score: a confidence in [0, 1], got {self.score}")


@dataclass(frozen=True, eq=False)
class Perception:
    """Everything perceived in one view."""

    brands: tuple[BrandDetection, ...] = ()
    objects: tuple[ObjectDetection, ...] = ()

    def brands_of(self, product_slug: str) -> list[BrandDetection]:
        """The brand detections naming ``product_slug``, the most confident first."""
        return sorted((b for b in self.brands if b.product_slug == product_slug), key=lambda b: -b.score)

    def object_of(self, instance: int) -> ObjectDetection | None:
        return next((o for o in self.objects if o.instance == instance), None)


@runtime_checkable
class Perceiver(Protocol):
    """Perception of one RGB-D view: ``colour`` (H, W, 3) RGB ``uint8``, ``depth_mm`` (H, W) aligned depth in mm
    (0: nothing measured), the colour camera's ``intrinsics``."""

    def perceive(
        self, colour: NDArray[np.uint8], depth_mm: NDArray[np.generic], intrinsics: Intrinsics
    ) -> Perception: ...


def check_view(colour: NDArray[np.generic], depth_mm: NDArray[np.generic], intrinsics: Intrinsics) -> None:
    """Raise ValueError naming the field when the images do not match the intrinsics' size."""
    size = (intrinsics.height, intrinsics.width)
    if np.shape(colour) != (*size, 3):
        raise ValueError(f"colour: expected shape {(*size, 3)} for the intrinsics, got {np.shape(colour)}")
    if np.shape(depth_mm) != size:
        raise ValueError(f"depth_mm: expected shape {size} for the intrinsics, got {np.shape(depth_mm)}")


class BrandMaskLike(Protocol):
    """What :func:`brand_detections` reads of the segmenter's ``BrandMask`` (no torch import needed here)."""

    @property
    def product(self) -> str: ...
    @property
    def mask(self) -> Mask: ...
    @property
    def score(self) -> float: ...
    @property
    def rect(self) -> RotatedRect: ...
    @property
    def reading_deg(self) -> float: ...


def brand_detections(masks: Iterable[BrandMaskLike]) -> tuple[BrandDetection, ...]:
    """The brand-name segmenter's masks as detections (scores clipped into [0, 1])."""
    return tuple(
        BrandDetection(m.product, np.asarray(m.mask, bool), m.rect, float(m.reading_deg), min(1.0, max(0.0, m.score)))
        for m in masks
    )


LabelSupply = Sequence[LabelRecord] | Callable[[], Sequence[LabelRecord]]


@dataclass(frozen=True)
class GroundTruthPerceiver:
    """Perception from a view's own labels (the "ground truth" switch of the trials).

    ``labels``: the view's label records (polygons in px), or a callable returning the current view's (the simulated
    cell renders and annotates each view it takes); ``instance_slugs``: each instance's product slug. Brand names
    less than half visible are dropped (the paper's visibility rule: Table II counts brand names at least half
    visible); a brand label without a reading direction gets the long-side guess of :mod:`labeling.criteria`.
    Every detection scores 1.
    """

    labels: LabelSupply
    instance_slugs: Mapping[int, str] = field(default_factory=dict)
    min_visible_fraction: float = 0.5

    def perceive(self, colour: NDArray[np.uint8], depth_mm: NDArray[np.generic], intrinsics: Intrinsics) -> Perception:
        check_view(colour, depth_mm, intrinsics)
        labels = self.labels() if callable(self.labels) else self.labels
        return perception_from_labels(
            labels, self.instance_slugs, intrinsics.width, intrinsics.height, self.min_visible_fraction
        )


def perception_from_labels(
    labels: Sequence[LabelRecord],
    instance_slugs: Mapping[int, str],
    width: int,
    height: int,
    min_visible_fraction: float = 0.5,
) -> Perception:
    """Rasterise label records (pycocotools' rasterisation, as every mask of the project) into detections.

    Raises ValueError naming the label when an instance has no product in ``instance_slugs``.
    """
    brands: list[BrandDetection] = []
    objects: list[ObjectDetection] = []
    for i, label in enumerate(labels):
        if label.kind == LabelKind.barcode:
            continue
        slug = instance_slugs.get(label.instance)
        if label.kind == LabelKind.brandname:
            if slug is None:
                raise ValueError(f"labels[{i}].instance: {label.instance} has no product in instance_slugs")
            fraction = label.visible_fraction
            if fraction is not None and fraction < min_visible_fraction:
                continue
            mask = polygon_mask(label.parts, width, height)
            if int(mask.sum()) < MIN_BRAND_PX:
                continue  # a sliver at a grazing angle: nothing to grasp by, and the FCN drops such areas too
            rect = mask_rotated_rect(mask)
            if rect is None:  # a polygon thinner than a pixel covers no pixel centre
                continue
            reading = label.reading_deg if label.reading_deg is not None else guess_reading_deg(rect.angle_deg)
            brands.append(BrandDetection(slug, mask, rect, wrap_reading(reading), 1.0, label.instance))
        else:
            mask = polygon_mask(label.parts, width, height)
            if mask.any():
                objects.append(ObjectDetection(label.instance, slug, mask, 1.0))
    return Perception(tuple(brands), tuple(objects))
