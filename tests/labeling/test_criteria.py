from __future__ import annotations

import pytest

from labeling.criteria import meets_brandname_criterion


@pytest.mark.parametrize(
    ("angle", "visible", "expected"),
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
    ],
)
def test_brandname_criterion(angle: float, visible: float | None, expected: bool) -> None:
    assert meets_brandname_criterion(angle, visible) is expected
