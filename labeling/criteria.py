"""The label criteria of the brand-name paper, in one place for the API, editor, generator and exporters."""

from __future__ import annotations

BRANDNAME_MAX_ABS_ANGLE_DEG = 45.0
"""A brand name is labelled only if its long side is within ±45° of the image horizontal."""

BRANDNAME_MIN_VISIBLE_FRACTION = 0.5
"""... and at least about half of it is visible."""


def meets_brandname_criterion(angle_deg: float, visible_fraction: float | None = None) -> bool:
    """The rotation-variant brand-name criterion.

    ``angle_deg`` is the long-side angle in degrees wrapped to [-90, 90); ``visible_fraction`` in [0, 1] is the
    visible share of the brand name (None when unknown, e.g. a manual polygon drawn around what is visible,
    which then counts as visible).
    """
    if abs(angle_deg) > BRANDNAME_MAX_ABS_ANGLE_DEG:
        return False
    return visible_fraction is None or visible_fraction >= BRANDNAME_MIN_VISIBLE_FRACTION
