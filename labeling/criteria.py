"""The label criteria of the brand-name paper, in one place for the API, editor, generator and exporters.

Angles: degrees, counter-clockwise from the image's +x axis with the image's y axis pointing up (so a polygon's
long side rising to the right on screen has a positive angle although image rows grow downwards).
"""

from __future__ import annotations

import math

BRANDNAME_MAX_ABS_READING_DEG = 45.0
"""A brand name is labelled only if it reads within ±45° of the image horizontal (not upside down)."""

BRANDNAME_MIN_VISIBLE_FRACTION = 0.5
"""... and at least about half of it is visible."""


def wrap_reading(deg: float) -> float:
    """A direction in degrees wrapped to (-180, 180]."""
    wrapped = math.fmod(deg, 360.0)
    if wrapped <= -180.0:
        wrapped += 360.0
    elif wrapped > 180.0:
        wrapped -= 360.0
    return float(wrapped)


def guess_reading_deg(long_side_deg: float) -> float:
    """The reading direction guessed from a brand name's long side alone (an imported or hand-drawn polygon):
    text along the long side, read left to right, i.e. the long-side angle itself (in [-90, 90)). A brand name
    upside down on screen gets a guess 180° off, which is why guesses are flagged for someone to confirm."""
    return wrap_reading(long_side_deg)


def is_visible_brandname(visible_fraction: float | None) -> bool:
    """At least half visible (the paper's "more than 50% of the brandname is visible"); unknown counts as
    visible: a polygon drawn by hand around what is visible."""
    return visible_fraction is None or visible_fraction >= BRANDNAME_MIN_VISIBLE_FRACTION


def meets_brandname_criterion(reading_deg: float, visible_fraction: float | None = None) -> bool:
    """The rotation-variant brand-name criterion, which selects the brand names a segmenter is trained on.

    The paper (Sec. IV-1): "We want to detect a brandname only when its angle between horizontal line ranges
    from -45° to 45°, for example, we do not want the brandname is upside down … we expect to see the
    brandname segmentation only in one out of four predictions." So the rule is about the *reading direction*:
    ``reading_deg`` is the direction in which the text reads, left to right along its baseline, in degrees in
    (-180, 180] (counter-clockwise from the image's +x axis, y up); it must lie within [-45°, 45°]. A brand name
    at 180° (upside down) fails although its long side is horizontal. ``visible_fraction`` in [0, 1] is the
    visible share of the brand name (None when unknown, which counts as visible).
    """
    if abs(wrap_reading(reading_deg)) > BRANDNAME_MAX_ABS_READING_DEG:
        return False
    return is_visible_brandname(visible_fraction)
