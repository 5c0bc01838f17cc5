from __future__ import annotations

import pytest

from labeling.criteria import guess_reading_deg, is_visible_brandname, meets_brandname_criterion, wrap_reading


@pytest.mark.parametrize(
    ("reading", "visible", "expected"),
    [
        (0.0, None, True),
        (45.0, None, True),
        (-45.0, 1.0, True),
        (45.01, None, False),
        (-60.0, 1.0, False),
        (-90.0, None, False),
        (10.0, 0.5, True),
        (10.0, 0.49, False),
        (10.0, 0.0, False),
        # the reading direction, not the undirected long side: upside down fails although the long side is level
        (180.0, None, False),
        (-179.0, 1.0, False),
        (135.0, 1.0, False),
        (-135.0, 1.0, False),
        (359.0, 1.0, True),  # wrapped first: -1°
    ],
)
def test_brandname_criterion(reading: float, visible: float | None, expected: bool) -> None:
    assert meets_brandname_criterion(reading, visible) is expected


@pytest.mark.parametrize(
    ("deg", "wrapped"), [(0.0, 0.0), (180.0, 180.0), (-180.0, 180.0), (190.0, -170.0), (-190.0, 170.0), (540.0, 180.0)]
)
def test_reading_directions_wrap_to_minus_180_exclusive_180_inclusive(deg: float, wrapped: float) -> None:
    assert wrap_reading(deg) == pytest.approx(wrapped)


def test_a_guess_reads_along_the_long_side_and_visibility_ignores_the_angle() -> None:
    assert guess_reading_deg(30.0) == 30.0 and guess_reading_deg(-90.0) == -90.0
    assert is_visible_brandname(None) and is_visible_brandname(0.5) and not is_visible_brandname(0.49)
