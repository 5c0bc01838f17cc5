"""Per-shape "well attached" thresholds of the suction cup, calibrated from seeded suction picks in the simulated
cell, as a lab sets its thresholds per product from trial picks (:mod:`robot.suction_signal`: "Thresholds are per
product (a porous box never seals as well as a smooth can)").

A cup on a box's flat face seals all round and the default thresholds hold. On the curved wall of a lying cylinder
part of the lip may stay open: a pick that holds can read a vacuum level well under the default 0.6 (in the paper's
cell down to 0.17), so the machine would let go of objects it holds and try again. The calibration runs ``tries``
suction picks of lying cylinders (:func:`robot.sim_trials.suction_trial`, on seeds apart from any trial's), reads the
slow filtered level at the end of each hold, and sets ``attached`` midway between the highest level of a pick that
dropped its object and the lowest of one that held (``on_tip`` below it); where those overlap or either is missing
the defaults stay.

Units: vacuum levels in [0, 1].
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from robot.sim_cell import SimCell
from robot.sim_trials import suction_trial
from robot.suction_signal import SuctionThresholds

log = logging.getLogger(__name__)

CALIBRATION_SEED = 90_000  # far from the trials' seeds


@dataclass(frozen=True)
class Calibration:
    """What the picks showed: the slow level at the end of each hold, for the picks that held and those that
    dropped, and the thresholds chosen (None: the defaults)."""

    held: tuple[float, ...]
    dropped: tuple[float, ...]
    thresholds: SuctionThresholds | None

    def describe(self) -> str:
        if not self.held or not self.dropped:
            return f"{len(self.held)} held, {len(self.dropped)} dropped: defaults kept"
        span = f"held ≥ {min(self.held):.2f}, dropped ≤ {max(self.dropped):.2f}"
        if self.thresholds is None:
            return f"{len(self.held)} held, {len(self.dropped)} dropped ({span}: they overlap): defaults kept"
        return f"{len(self.held)} held, {len(self.dropped)} dropped ({span}): attached ≥ {self.thresholds.attached:.2f}"


def calibrate_cylinders(cell: SimCell, tries: int = 40, seed: int = CALIBRATION_SEED) -> Calibration:
    """``tries`` seeded suction picks of lying cylinders in ``cell`` (reset by each), and the thresholds they
    support (module docstring)."""
    if tries < 2:
        raise ValueError(f"tries: at least 2, got {tries}")
    held: list[float] = []
    dropped: list[float] = []
    for k in range(tries):
        result = suction_trial(cell, seed + k, "cylinder")
        if result.reason is not None and result.reason.startswith("unreachable"):
            continue
        (held if result.success else dropped).append(float(cell.suction.signal.slow))
    default = SuctionThresholds()
    thresholds = None
    if held and dropped and min(held) > max(dropped):
        attached = min(default.attached, (min(held) + max(dropped)) / 2)
        on_tip = min(default.on_tip, max(dropped) + (attached - max(dropped)) / 2)
        thresholds = SuctionThresholds(on_tip=on_tip, attached=attached)
    out = Calibration(tuple(held), tuple(dropped), thresholds)
    log.info("suction thresholds for cylinders: %s", out.describe())
    return out
