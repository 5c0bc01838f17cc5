"""The label fields no training format has a slot for, carried as namespaced attributes so that an export read
back by our importers (or by anyone's script) keeps them: a brand name's reading direction (degrees in
(-180, 180], counter-clockwise from the image's +x axis with y up), whether it was only guessed, and the visible
fraction. COCO puts them in an annotation's ``attributes``, LabelMe in each shape, CVAT in declared attributes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from labeling.formats.model import ExportLabel
from labeling.formats.problems import Problems

READING_DEG = "textpnp:reading_deg"
READING_GUESSED = "textpnp:reading_guessed"
VISIBLE_FRACTION = "textpnp:visible_fraction"


def label_attributes(label: ExportLabel) -> dict[str, float | bool]:
    """The namespaced attributes of ``label`` that it has values for (full precision: an angle of exactly 45°
    stays on its side of the rule)."""
    out: dict[str, float | bool] = {}
    if label.reading_deg is not None:
        out[READING_DEG] = label.reading_deg
        out[READING_GUESSED] = label.reading_guessed
    if label.visible_fraction is not None:
        out[VISIBLE_FRACTION] = label.visible_fraction
    return out


@dataclass(frozen=True)
class ReadAttributes:
    """What an imported label brings: a confirmed reading direction (None: guess it again from the long side)
    and its visible fraction."""

    reading_deg: float | None = None
    visible_fraction: float | None = None


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def read_attributes(data: Any, field: str, problems: Problems) -> ReadAttributes:
    """The namespaced attributes in ``data`` (any mapping; other keys are ignored), each checked; a bad value is
    added to ``problems`` under ``field``."""
    if not isinstance(data, Mapping):
        return ReadAttributes()
    reading = data.get(READING_DEG)
    visible = data.get(VISIBLE_FRACTION)
    if reading is not None and not (_finite(reading) and -180.0 <= reading <= 180.0):
        problems.add(f"{field}.{READING_DEG}", f"must be a number of degrees in [-180, 180], got {reading!r}")
        reading = None
    if visible is not None and not (_finite(visible) and 0.0 <= visible <= 1.0):
        problems.add(f"{field}.{VISIBLE_FRACTION}", f"must be a number in [0, 1], got {visible!r}")
        visible = None
    if data.get(READING_GUESSED) is True:
        reading = None  # only a guess: the importing service guesses again and flags it
    return ReadAttributes(None if reading is None else float(reading), None if visible is None else float(visible))
