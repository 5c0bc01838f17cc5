"""The filtered suction signal: nothing during the grace window, "well attached" only while a seal holds."""

from __future__ import annotations

import numpy as np
import pytest

from robot.suction_signal import SuctionSignal, SuctionThresholds


def _feed(signal: SuctionSignal, t0: float, t1: float, level: float, dt: float = 0.002) -> list[tuple[bool, bool]]:
    out = []
    for t in np.arange(t0, t1, dt):
        signal.update(float(t), level)
        out.append((signal.something_on_tip, signal.well_attached))
    return out


def test_the_signal_follows_a_seal_made_held_and_lost() -> None:
    signal = SuctionSignal(SuctionThresholds(grace_s=0.3))
    _feed(signal, 0.0, 0.1, 0.0)
    signal.switched_on(0.1)
    during_grace = _feed(signal, 0.1, 0.39, 0.95)
    assert not any(tip or held for tip, held in during_grace)  # the hose evacuates: no verdict yet
    held = _feed(signal, 0.4, 1.0, 0.95)
    assert all(tip and attached for tip, attached in held[-100:])
    dropped = _feed(signal, 1.0, 1.3, 0.05)  # the object fell: air flows again
    assert not dropped[-1][1] and not dropped[-1][0]
    # the drop is seen within a few fast time constants, long before the slow filter forgets
    first_false = next(i for i, (_, attached) in enumerate(dropped) if not attached)
    assert first_false * 0.002 < 0.05
    signal.switched_off(1.3)
    _feed(signal, 1.31, 1.5, 0.95)
    assert not signal.well_attached and not signal.something_on_tip


def test_a_leaking_seal_is_on_the_tip_but_not_attached() -> None:
    signal = SuctionSignal(SuctionThresholds(on_tip=0.25, attached=0.6))
    signal.switched_on(0.0)
    _feed(signal, 0.0, 1.0, 0.4)
    assert signal.something_on_tip and not signal.well_attached


def test_the_filters_do_not_depend_on_the_sampling_rate() -> None:
    fast, slow = SuctionSignal(), SuctionSignal()
    for s, dt in ((fast, 0.001), (slow, 0.01)):
        s.update(0.0, 0.0)
        _feed(s, dt, 0.1 + dt / 2, 1.0, dt)
    assert fast.slow == pytest.approx(slow.slow, abs=0.01)
    assert fast.fast == pytest.approx(slow.fast, abs=0.01)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"on_tip": 1.5}, "on_tip"),
        ({"attached": 0.1}, "attached"),
        ({"slow_tau_s": 0}, "slow_tau_s"),
        ({"grace_s": -1}, "grace_s"),
    ],
)
def test_bad_thresholds_are_named(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        SuctionThresholds(**kwargs)


def test_readings_out_of_order_or_not_finite_are_refused() -> None:
    signal = SuctionSignal()
    signal.update(1.0, 0.5)
    with pytest.raises(ValueError, match="t_s"):
        signal.update(0.5, 0.5)
    with pytest.raises(ValueError, match="level"):
        signal.update(2.0, float("nan"))
