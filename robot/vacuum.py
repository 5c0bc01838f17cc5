"""The real suction cup: a vacuum valve on a UR controller's standard digital output, switched through ur-rtde's
``rtde_io.RTDEIOInterface.setStandardDigitalOut``, and its vacuum sensor read through
``rtde_receive.RTDEReceiveInterface``: an analog sensor on standard analog input 0 or 1 (volts, scaled to a vacuum
level in [0, 1]) or a vacuum switch on a standard digital input (on: 1, off: 0). Every reading feeds
:class:`robot.suction_signal.SuctionSignal`, so :attr:`RTDEVacuum.something_on_tip` and
:attr:`RTDEVacuum.well_attached` are the filtered signals NimbRo uses.

Both interfaces talk RTDE on the controller's port 30004 only (ur-rtde 1.6.5: the IO interface sets up its input
recipes — ``input_int_register_23`` with ``standard_digital_output_mask`` / ``standard_digital_output`` is its second
— and sends data packages; it needs no script on the controller). They come from injected factories
(``host → interface``) as in :mod:`capture.ur_rtde`, so tests connect the real ur-rtde interfaces to a fake RTDE peer in
another process (``tests/capture/fake_rtde.py``); ``ur-rtde`` is imported only by the default factories.

Scaling: ``level = (volts - volts_atmosphere) / (volts_full_vacuum - volts_atmosphere)``, clipped to [0, 1] by the
signal; 0 is the reading with the cup open to the air, 1 with it sealed at the pump's full vacuum. Either order works
(a sensor whose voltage falls with vacuum has ``volts_full_vacuum < volts_atmosphere``). Times are
``time.monotonic()`` seconds unless a clock is injected.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any, Protocol

from capture.ur_rtde import PACKAGE_HINT, _connect, _driver
from robot.hardware import BackendUnavailable, ToolError
from robot.rtde_probe import check_rtde
from robot.suction_signal import SuctionSignal, SuctionThresholds

log = logging.getLogger(__name__)

# what the receive interface asks the controller to stream, no more
RECEIVE_VARIABLES = ["timestamp", "standard_analog_input0", "standard_analog_input1", "actual_digital_input_bits"]
__all__ = ["PACKAGE_HINT", "RECEIVE_VARIABLES", "IOInterface", "RTDEVacuum", "VacuumReceive"]


class IOInterface(Protocol):
    """What this module uses of ``rtde_io.RTDEIOInterface``."""

    def setStandardDigitalOut(self, output_id: int, signal_level: bool) -> bool: ...  # noqa: N802 (ur-rtde's names)

    def disconnect(self) -> None: ...


class VacuumReceive(Protocol):
    """What this module reads of ``rtde_receive.RTDEReceiveInterface``."""

    def getStandardAnalogInput0(self) -> float: ...  # noqa: N802 (ur-rtde's names)

    def getStandardAnalogInput1(self) -> float: ...  # noqa: N802 (ur-rtde's names)

    def getDigitalInState(self, input_id: int) -> bool: ...  # noqa: N802 (ur-rtde's names)

    def getTimestamp(self) -> float: ...  # noqa: N802 (ur-rtde's names)

    def disconnect(self) -> None: ...


def default_io(host: str) -> IOInterface:
    check_rtde(host)  # ur-rtde would block forever on a peer that accepts but never answers
    io: IOInterface = _driver("rtde_io").RTDEIOInterface(host)
    return io


def default_receive(host: str) -> VacuumReceive:
    check_rtde(host)
    receive: VacuumReceive = _driver("rtde_receive").RTDEReceiveInterface(host, -1.0, RECEIVE_VARIABLES)
    return receive


class RTDEVacuum:
    """A :class:`~robot.hardware.Suction` on a UR controller's IO.

    ``output``: the standard digital output (0–7) that opens the vacuum valve. The sensor: ``analog_input`` (0 or 1)
    with ``volts_atmosphere`` / ``volts_full_vacuum``, or ``digital_input`` (0–7, a vacuum switch) — exactly one.
    ``thresholds``: the filters' thresholds (per product: set :attr:`signal`'s thresholds before a pick).
    ``first_state_s``: how long to wait for the controller's first data package."""

    def __init__(
        self,
        host: str,
        *,
        output: int,
        analog_input: int | None = 0,
        digital_input: int | None = None,
        volts_atmosphere: float = 1.0,
        volts_full_vacuum: float = 5.0,
        thresholds: SuctionThresholds | None = None,
        clock: Callable[[], float] = time.monotonic,
        io_factory: Callable[[str], IOInterface] = default_io,
        receive_factory: Callable[[str], VacuumReceive] = default_receive,
        first_state_s: float = 2.0,
    ) -> None:
        if not 0 <= output <= 7:
            raise ValueError(f"output: a standard digital output 0-7, got {output}")
        if (analog_input is None) == (digital_input is None):
            raise ValueError("analog_input / digital_input: give exactly one vacuum sensor input")
        if analog_input is not None and analog_input not in (0, 1):
            raise ValueError(f"analog_input: standard analog input 0 or 1, got {analog_input}")
        if digital_input is not None and not 0 <= digital_input <= 7:
            raise ValueError(f"digital_input: a standard digital input 0-7, got {digital_input}")
        if analog_input is not None and not (
            math.isfinite(volts_atmosphere)
            and math.isfinite(volts_full_vacuum)
            and volts_atmosphere != volts_full_vacuum
        ):
            raise ValueError(
                f"volts_atmosphere / volts_full_vacuum: two different finite voltages, got {volts_atmosphere}, "
                f"{volts_full_vacuum}"
            )
        self.host, self.output = host, output
        self.analog_input, self.digital_input = analog_input, digital_input
        self.volts_atmosphere, self.volts_full_vacuum = volts_atmosphere, volts_full_vacuum
        self.signal = SuctionSignal(thresholds)
        self._clock = clock
        self._on = False
        self._receive: VacuumReceive = _connect(receive_factory, host, "receive")
        try:
            self._first_state(first_state_s)
            self._io: IOInterface = _connect(io_factory, host, "IO")
        except BaseException:
            self._receive.disconnect()  # its streaming thread and connection would outlive the failed open
            raise

    def _first_state(self, timeout_s: float) -> None:
        """Wait for the first data package (the receive interface streams in the background: 0 until then)."""
        deadline = time.monotonic() + timeout_s
        while self._receive.getTimestamp() <= 0.0:
            if time.monotonic() > deadline:
                raise BackendUnavailable(f"ur-rtde://{self.host}: connected, but no IO state in {timeout_s:g} s")
            time.sleep(0.005)

    def close(self) -> None:
        """Switch the vacuum off and disconnect both interfaces."""
        try:
            if self._on:
                self.vacuum_off()
        finally:
            for interface in (self._io, self._receive):
                try:
                    interface.disconnect()
                except (RuntimeError, OSError) as exc:
                    log.warning("ur-rtde://%s: disconnect: %s", self.host, exc)

    def _write(self, level: bool) -> None:
        try:
            ok = self._io.setStandardDigitalOut(self.output, level)
        except RuntimeError as exc:
            raise ToolError(f"ur-rtde://{self.host}: setStandardDigitalOut({self.output}, {level}): {exc}") from None
        if not ok:
            raise ToolError(f"ur-rtde://{self.host}: setStandardDigitalOut({self.output}, {level}) was not sent")

    def vacuum_on(self) -> None:
        self._write(True)
        self._on = True
        self.signal.switched_on(self._clock())

    def vacuum_off(self) -> None:
        self._write(False)
        self._on = False
        self.signal.switched_off(self._clock())

    @property
    def vacuum_is_on(self) -> bool:
        """Whether this object last switched the valve on."""
        return self._on

    def level(self) -> float:
        """One raw reading, as a vacuum level (0 air, 1 full vacuum; not clipped)."""
        try:
            if self.digital_input is not None:
                return 1.0 if self._receive.getDigitalInState(self.digital_input) else 0.0
            read: Any = (
                self._receive.getStandardAnalogInput0
                if self.analog_input == 0
                else self._receive.getStandardAnalogInput1
            )
            volts = float(read())
        except RuntimeError as exc:
            raise ToolError(f"ur-rtde://{self.host}: reading the vacuum sensor: {exc}") from None
        return (volts - self.volts_atmosphere) / (self.volts_full_vacuum - self.volts_atmosphere)

    def read(self) -> float:
        """Take a reading and feed it to the signal; the level."""
        level = self.level()
        self.signal.update(self._clock(), level)
        return level

    @property
    def something_on_tip(self) -> bool:
        self.read()
        return self.signal.something_on_tip

    @property
    def well_attached(self) -> bool:
        self.read()
        return self.signal.well_attached
