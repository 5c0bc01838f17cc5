"""The RTDE vacuum at its protocol boundary: ur-rtde's own ``RTDEIOInterface`` and ``RTDEReceiveInterface`` connected
to a fake RTDE peer in another process (``tests/capture/fake_rtde.py``), which logs the digital-out writes it
receives and plays a vacuum sensor behind the valve."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from robot.backends import open_suction
from robot.cell_file import default_cell
from robot.hardware import BackendUnavailable, Suction
from robot.vacuum import RTDEVacuum
from tests.fake_peers import ROOT, loopback, peers

Start = Callable[..., str]
OUTPUT = 5  # the valve's standard digital output: bit 5, mask 32


@pytest.fixture
def rtde_peer(request: pytest.FixtureRequest) -> Iterator[Start]:
    with peers(request.node.nodeid, 30004) as launch:
        yield lambda *options: launch("tests.capture.fake_rtde", 30004, *options)


class Clock:
    """Seconds that move only when told: the signal's grace window without sleeping."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _until(vacuum: RTDEVacuum, wanted: Callable[[float], bool]) -> float:
    """Read the sensor until the peer's stream shows what the valve did (ur-rtde receives in the background)."""
    deadline = time.monotonic() + 5.0
    while not wanted(level := vacuum.level()):
        assert time.monotonic() < deadline, f"the sensor stayed at {level}"
        time.sleep(0.01)
    return level


def _writes(log: Path) -> list[tuple[int, int]]:
    if not log.exists():  # the peer writes its log at the first data package
        return []
    packages = [json.loads(line) for line in log.read_text().splitlines()]
    return [
        (p["values"]["standard_digital_output_mask"], p["values"]["standard_digital_output"])
        for p in packages
        if "standard_digital_output_mask" in p["values"]
    ]


def test_the_valve_writes_reach_the_controller_and_the_sensor_gives_the_signals(
    rtde_peer: Start, tmp_path: Path
) -> None:
    log = tmp_path / "rtde.log"
    # a sensor reading 1.0 V open to the air, 4.6 V sealed (of 1.0 .. 5.0 V: level 0.9) while output 5 is on
    host = rtde_peer("--analog-input0", "1.0", "--vacuum-analog", f"{OUTPUT},0,4.6", "--log", str(log))
    clock = Clock()
    vacuum = RTDEVacuum(host, output=OUTPUT, analog_input=0, volts_atmosphere=1.0, volts_full_vacuum=5.0, clock=clock)
    try:
        assert isinstance(vacuum, Suction)
        assert not vacuum.well_attached and not vacuum.something_on_tip  # off
        assert _writes(log) == []
        vacuum.vacuum_on()
        assert _until(vacuum, lambda level: level > 0.5) == pytest.approx(0.9)
        clock.t += 0.1
        assert not vacuum.well_attached and not vacuum.something_on_tip  # within the 0.3 s grace window
        clock.t += 0.3
        assert vacuum.something_on_tip and vacuum.well_attached
        assert _writes(log) == [(1 << OUTPUT, 1 << OUTPUT)]  # bit 5 set, nothing else touched
        vacuum.vacuum_off()
        clock.t += 0.05
        assert _until(vacuum, lambda level: level < 0.5) == pytest.approx(0.0)
        assert not vacuum.well_attached and not vacuum.something_on_tip
    finally:
        vacuum.close()
    assert _writes(log) == [(1 << OUTPUT, 1 << OUTPUT), (1 << OUTPUT, 0)]


def test_a_cup_in_free_air_never_reports_attached(rtde_peer: Start) -> None:
    host = rtde_peer("--analog-input1", "1.3")  # the valve opens, but nothing seals the cup: 0.075 of full vacuum
    clock = Clock()
    vacuum = RTDEVacuum(host, output=OUTPUT, analog_input=1, clock=clock)
    try:
        vacuum.vacuum_on()
        for _ in range(10):
            clock.t += 0.1
            assert vacuum.read() == pytest.approx(0.075)
            assert not vacuum.something_on_tip and not vacuum.well_attached
    finally:
        vacuum.close()


def test_a_vacuum_switch_on_a_digital_input(rtde_peer: Start) -> None:
    host = rtde_peer("--vacuum-switch", f"{OUTPUT},3")
    clock = Clock()
    vacuum = RTDEVacuum(host, output=OUTPUT, analog_input=None, digital_input=3, clock=clock)
    try:
        vacuum.vacuum_on()
        assert _until(vacuum, lambda level: level == 1.0) == 1.0
        clock.t += 0.5
        assert vacuum.well_attached
        vacuum.vacuum_off()
        assert _until(vacuum, lambda level: level == 0.0) == 0.0
        assert not vacuum.well_attached
    finally:
        vacuum.close()


def test_bad_configuration_and_no_controller() -> None:
    with pytest.raises(ValueError, match="output: a standard digital output 0-7"):
        RTDEVacuum("127.0.0.1", output=9)
    with pytest.raises(ValueError, match="exactly one"):
        RTDEVacuum("127.0.0.1", output=1, analog_input=0, digital_input=2)
    with pytest.raises(ValueError, match="volts_atmosphere"):
        RTDEVacuum("127.0.0.1", output=1, volts_atmosphere=2.0, volts_full_vacuum=2.0)
    nobody = loopback(7, 30004)  # no peer there
    with pytest.raises(BackendUnavailable, match=rf"ur-rtde://{nobody}: cannot connect"):
        RTDEVacuum(nobody, output=1)


# a peer on port 30004 that accepts connections and then says nothing ("silent") or not RTDE ("garbage")
MUTE_PEER = """
import socket, sys, threading
server = socket.create_server((sys.argv[1], 30004))
print("ready", flush=True)
def serve(conn):
    while conn.recv(100):
        if sys.argv[2] == "garbage":
            conn.sendall(b"HTTP/1.0 400 Bad Request\\r\\n")
while True:
    threading.Thread(target=serve, args=(server.accept()[0],), daemon=True).start()
"""
# the cup opened in a process of its own: ur-rtde blocks with the GIL held, so a hang cannot be timed out in-process
OPEN_CUP = """
import sys
from robot.hardware import BackendUnavailable
from robot.vacuum import RTDEVacuum
try:
    RTDEVacuum(sys.argv[1], output=1)
except BackendUnavailable as exc:
    print(exc)
"""


@pytest.mark.parametrize("mode", ["silent", "garbage"])
def test_a_peer_that_accepts_but_does_not_speak_rtde_is_refused_in_time(mode: str) -> None:
    host = loopback(11 if mode == "silent" else 12, 30004)
    peer = subprocess.Popen(
        [sys.executable, "-c", MUTE_PEER, host, mode], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert peer.stdout is not None and peer.stdout.readline().strip() == "ready"
        try:
            done = subprocess.run(
                [sys.executable, "-c", OPEN_CUP, host], cwd=ROOT, capture_output=True, text=True, timeout=30
            )
        except subprocess.TimeoutExpired:
            pytest.fail(f"opening the cup on a {mode} peer hung")
        wanted = "no RTDE answer in 2 s" if mode == "silent" else "does not speak RTDE"
        assert done.stdout.startswith(f"ur-rtde://{host}: ") and wanted in done.stdout, done.stdout + done.stderr
    finally:
        peer.terminate()
        peer.communicate(timeout=10)


def test_the_cell_file_picks_the_real_cup_on_the_ur3s_controller(rtde_peer: Start, tmp_path: Path) -> None:
    log = tmp_path / "rtde.log"
    host = rtde_peer("--analog-input1", "0.5", "--vacuum-analog", "6,1,9.5", "--log", str(log))
    cell = default_cell()
    ur3 = dataclasses.replace(cell.arms["ur3"], backend=f"ur-rtde://{host}")
    suction = dataclasses.replace(
        cell.tools.suction, output=6, analog_input=1, volts_atmosphere=0.5, volts_full_vacuum=9.5
    )
    real = dataclasses.replace(
        cell, arms={**cell.arms, "ur3": ur3}, tools=dataclasses.replace(cell.tools, suction=suction)
    )
    clock = Clock()
    vacuum = open_suction(real, clock=clock)
    assert isinstance(vacuum, RTDEVacuum)
    try:
        vacuum.vacuum_on()
        assert _until(vacuum, lambda level: level > 0.5) == pytest.approx(1.0)
        clock.t += 0.5
        assert vacuum.well_attached
    finally:
        vacuum.close()  # switches the valve off first
    assert _writes(log) == [(1 << 6, 1 << 6), (1 << 6, 0)]
