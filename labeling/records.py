"""Plain records that the pipelines (synth, capture, robot) hand to the server, which stores them.

Pixel coordinates have their origin at the image's top-left corner and run along pixel edges; poses are 4 × 4
row-major ``T_a_b`` matrices in mm.
"""

from __future__ import annotations

from dataclasses import dataclass

from labeling.geometry import Parts
from labeling.vocabulary import BrandFacing, LabelKind


@dataclass(frozen=True)
class LabelRecord:
    """A label a pipeline made: its kind, the object instance it belongs to, its polygon parts (px), where known
    the visible share of the labelled region in [0, 1] (BOP's ``visib_fract``) and, for a brand name, the
    direction its text reads (degrees in (-180, 180], counter-clockwise from the image's +x axis, y up)."""

    kind: LabelKind
    instance: int
    parts: Parts
    visible_fraction: float | None = None
    reading_deg: float | None = None


@dataclass(frozen=True)
class ObjectRecord:
    """An object placed in a scene: the product's slug, its instance number in the scene, ``T_world_obj`` (mm)
    and which way its brand-name face points."""

    product: str
    instance: int
    T_world_obj: list[list[float]]
    brand_facing: BrandFacing
