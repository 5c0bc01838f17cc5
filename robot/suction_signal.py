"""The suction cup's "something on the tip" / "well attached" signal from a raw vacuum reading, filtered as NimbRo
filters its air-flow reading.

NimbRo Picking (APC 2016): "Air flow is measured by a pitot tube inside the linear extension. This is used to detect
whether an object was successfully grasped or lost during arm motion." The raw reading is noisy and jumps when the
vacuum switches on, so it is smoothed by two exponential filters, a fast one (reacts within tens of milliseconds:
"something blocks the tip") and a slow one (needs a sustained seal: "well attached"), and neither says anything for a
grace window after the vacuum is switched on, while the hose evacuates. Thresholds are per product (a porous box
never seals as well as a smooth can).

Units: the reading is a vacuum level in [0, 1] (0: atmospheric pressure at the tip, free air flow; 1: the fully
sealed vacuum the pump reaches), times in seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class SuctionThresholds:
    """Per-product thresholds on the filtered vacuum level: ``on_tip`` for the fast filter, ``attached`` for the
    slow one; time constants of the two filters (s) and the grace window after switching on (s)."""

    on_tip: float = 0.25
    attached: float = 0.6
    fast_tau_s: float = 0.02
    slow_tau_s: float = 0.15
    grace_s: float = 0.3

    def __post_init__(self) -> None:
        for name in ("on_tip", "attached"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ValueError(f"{name}: a vacuum level in (0, 1), got {value}")
        if self.attached < self.on_tip:
            raise ValueError(f"attached: must not be below on_tip ({self.on_tip}), got {self.attached}")
        for name in ("fast_tau_s", "slow_tau_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name}: a time constant > 0 s, got {getattr(self, name)}")
        if not self.grace_s >= 0.0:
            raise ValueError(f"grace_s: ≥ 0 s, got {self.grace_s}")


class SuctionSignal:
    """Feed raw vacuum readings with :meth:`update`; read :attr:`something_on_tip` and :attr:`well_attached`.

    Both are False while the vacuum is off and during the grace window after :meth:`switched_on`. The filters are
    first-order low-passes with the exact discrete gain ``1 - exp(-dt / tau)``, so the result does not depend on the
    sampling rate.
    """

    def __init__(self, thresholds: SuctionThresholds | None = None) -> None:
        self.thresholds = thresholds or SuctionThresholds()
        self._on_since: float | None = None
        self._t: float | None = None
        self.fast = 0.0
        self.slow = 0.0

    def switched_on(self, t_s: float) -> None:
        """The vacuum was switched on at ``t_s``."""
        self._on_since = t_s

    def switched_off(self, t_s: float) -> None:
        """The vacuum was switched off at ``t_s``; the filters keep decaying on later readings."""
        self._on_since = None

    def update(self, t_s: float, level: float) -> None:
        """One raw reading ``level`` (vacuum in [0, 1], clipped) taken at ``t_s`` (s, increasing)."""
        if not math.isfinite(level):
            raise ValueError(f"level: a finite vacuum reading, got {level}")
        level = min(1.0, max(0.0, level))
        if self._t is None:
            self.fast = self.slow = level
        else:
            dt = t_s - self._t
            if dt < 0:
                raise ValueError(f"t_s: readings must come in time order ({t_s} after {self._t})")
            th = self.thresholds
            self.fast += (1.0 - math.exp(-dt / th.fast_tau_s)) * (level - self.fast)
            self.slow += (1.0 - math.exp(-dt / th.slow_tau_s)) * (level - self.slow)
        self._t = t_s

    @property
    def live(self) -> bool:
        """The vacuum is on and its grace window has passed: the signals say something."""
        return self._live()

    def _live(self) -> bool:
        return (
            self._on_since is not None and self._t is not None and self._t - self._on_since >= self.thresholds.grace_s
        )

    @property
    def something_on_tip(self) -> bool:
        return self._live() and self.fast >= self.thresholds.on_tip

    @property
    def well_attached(self) -> bool:
        # the fast filter must agree: after a drop the slow one stays high for a few tens of ms
        return self._live() and self.slow >= self.thresholds.attached and self.fast >= self.thresholds.attached
