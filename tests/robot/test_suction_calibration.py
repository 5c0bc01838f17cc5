"""Per-shape suction thresholds calibrated from seeded picks of lying cylinders in the simulated cell."""

from __future__ import annotations

import pytest

from robot.sim_cell import SimCell
from robot.suction_calibration import calibrate_cylinders
from robot.suction_signal import SuctionThresholds


def test_the_threshold_separates_the_picks_that_held_from_those_that_dropped(sim_cell: SimCell) -> None:
    found = calibrate_cylinders(sim_cell, tries=24)
    assert found.held and found.dropped  # a lying cylinder's wall: some picks hold, some peel off
    assert found.thresholds is not None
    default = SuctionThresholds()
    # a held pick's level lies under the default "well attached", so the default would let go of it
    assert min(found.held) < default.attached
    assert max(found.dropped) < found.thresholds.on_tip < found.thresholds.attached < min(found.held)
    assert "attached ≥" in found.describe()


def test_too_few_tries_are_refused(sim_cell: SimCell) -> None:
    with pytest.raises(ValueError, match="tries: at least 2"):
        calibrate_cylinders(sim_cell, tries=1)
