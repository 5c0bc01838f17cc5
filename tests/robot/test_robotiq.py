"""The Robotiq gripper at its protocol boundary: :class:`robot.robotiq.RobotiqGripper` against a fake URCap server
in its own process (``fake_urcap``), over a real socket."""

from __future__ import annotations

import dataclasses
import socket
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from robot.backends import open_gripper
from robot.cell_file import default_cell
from robot.hardware import BackendUnavailable, Gripper, GripperError
from robot.robotiq import (
    GRIPPER_MODELS,
    ROBOTIQ_2F_85,
    ROBOTIQ_2F_140,
    URCAP_PORT,
    GripperModel,
    RobotiqGripper,
    Stroke,
    gripper_model,
)
from tests.fake_peers import peers

Start = Callable[..., str]


@pytest.fixture
def urcap(request: pytest.FixtureRequest) -> Iterator[Start]:
    """Start fake URCap servers (separate processes) with the options given; yields their host."""
    with peers(request.node.nodeid, URCAP_PORT) as launch:
        yield lambda *options: launch("tests.robot.fake_urcap", URCAP_PORT, "--activation-s", "0.1", *options)


def _gripper(host: str, **kwargs: float) -> RobotiqGripper:
    return RobotiqGripper(host, settle_s=0.01, timeout_s=kwargs.pop("timeout_s", 1.0), **kwargs)  # type: ignore[arg-type]


def test_the_activate_sequence_arrives_in_order(urcap: Start, tmp_path: Path) -> None:
    log = tmp_path / "urcap.log"
    gripper = _gripper(urcap("--log", str(log)))
    try:
        assert isinstance(gripper, Gripper)
        gripper.activate()
        assert gripper.status().sta == 3
    finally:
        gripper.disconnect()
    lines = log.read_text().splitlines()
    reset, act = lines.index("SET ACT 0"), lines.index("SET ACT 1")
    assert reset < lines.index("SET ATR 0") < act
    # the reset was confirmed (ACT and STA read back) before activating, and STA polled after
    assert "GET STA" in lines[reset:act] and "GET ACT" in lines[reset:act]
    assert "GET STA" in lines[act:]


def test_closing_on_an_object_reports_it_gripped(urcap: Start, tmp_path: Path) -> None:
    log = tmp_path / "urcap.log"
    gripper = _gripper(urcap("--object-at", "150", "--log", str(log)))
    try:
        gripper.activate()
        before = gripper.opening_mm
        assert gripper.close(speed=1.0, force=0.4) is True
        assert gripper.object_detected
        status = gripper.status()
        after = gripper.opening_mm
    finally:
        gripper.disconnect()
    assert status.obj == 2 and status.pos == 150 and status.pre == 255
    assert before == pytest.approx(140.0)  # a 2F-140 by default, fully open at POS 3
    assert after == pytest.approx(Stroke().mm(150)) and after < before  # the pads stopped on the object, ~49 mm
    assert "SET POS 255 SPE 255 FOR 102 GTO 1" in log.read_text().splitlines()


def test_closing_on_nothing_and_moving_to_an_opening(urcap: Start) -> None:
    gripper = _gripper(urcap())
    try:
        gripper.activate()
        assert gripper.move_to_mm(40.0) == 3
        assert gripper.opening_mm == pytest.approx(40.0, abs=0.62)  # a count is 0.62 mm on a 2F-140
        assert gripper.close() is False
        assert not gripper.object_detected
        assert gripper.status().obj == 3
        assert gripper.opening_mm == pytest.approx(0.0)
        gripper.open()
        assert gripper.opening_mm == pytest.approx(140.0)
    finally:
        gripper.disconnect()


def test_a_motion_before_activation_is_refused(urcap: Start) -> None:
    gripper = _gripper(urcap())
    try:
        with pytest.raises(GripperError, match=r"not activated \(GET STA answered 0\)"):
            gripper.close()
        with pytest.raises(ValueError, match="speed"):
            gripper.open(speed=2.0)
    finally:
        gripper.disconnect()


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        ("POS:malformed", r"sent 'GET POS', expected 'POS <0-255>', got 'POS \?!'"),
        ("POS:silent", r"no answer to 'GET POS' in 0.3 s"),
        ("POS:hangup", r"closed the connection after 'GET POS'"),
    ],
)
def test_a_bad_answer_is_a_gripper_error_naming_the_command(urcap: Start, fault: str, message: str) -> None:
    gripper = _gripper(urcap("--fault", fault), timeout_s=0.3)
    try:
        gripper.activate()  # ACT and STA still answer
        with pytest.raises(GripperError, match=message):
            _ = gripper.opening_mm
    finally:
        gripper.disconnect()


def test_no_server_is_backend_unavailable_naming_the_address() -> None:
    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with pytest.raises(BackendUnavailable, match=rf"robotiq://127.0.0.1:{port}: connection refused.*URCap"):
        RobotiqGripper("127.0.0.1", port)


@pytest.mark.parametrize(("model", "per_count_mm"), [(ROBOTIQ_2F_140, 140 / 227), (ROBOTIQ_2F_85, 85 / 227)])
def test_the_stroke_maps_counts_and_millimetres(model: GripperModel, per_count_mm: float) -> None:
    stroke = Stroke.of(model)
    full = model.stroke_mm
    # both models: the same register, the fingers' stops at 3 (open) and 230 (closed), linear between
    assert stroke.mm(3) == full and stroke.mm(230) == 0.0 and stroke.mm(255) == 0.0 and stroke.mm(0) == full
    assert stroke.counts(full) == 3 and stroke.counts(0.0) == 230
    assert stroke.mm(229) == pytest.approx(per_count_mm)
    assert all(abs(stroke.mm(stroke.counts(mm)) - mm) <= per_count_mm / 2 + 1e-9 for mm in np.linspace(0, full, 18))
    with pytest.raises(ValueError, match="opening_mm"):
        stroke.counts(full + 5.0)
    with pytest.raises(ValueError, match="open_counts"):
        Stroke(open_counts=200, closed_counts=100)
    assert Stroke() == Stroke.of(ROBOTIQ_2F_140)  # the cell's gripper by default
    assert Stroke.of(model, open_counts=5).open_counts == 5  # a unit's measured stops


def test_the_models_figures_and_the_register_fractions() -> None:
    assert set(GRIPPER_MODELS) == {"2f-140", "2f-85"} and gripper_model("2f-85") is ROBOTIQ_2F_85
    g = ROBOTIQ_2F_140
    assert (g.stroke_mm, g.force_n, g.speed_mm_s) == (140.0, (10.0, 125.0), (30.0, 250.0))
    assert g.pad_mm[0] == 27.0 and g.pad_mm[2] == 38.0
    assert g.force_at(0.0) == 10.0 and g.force_at(1.0) == 125.0 and g.force_at(0.2) == pytest.approx(33.0)
    assert g.speed_at(0.5) == pytest.approx(140.0)
    with pytest.raises(ValueError, match=r"gripper model: one of '2f-140', '2f-85', got '2f-200'"):
        gripper_model("2f-200")
    with pytest.raises(ValueError, match="force_n"):
        GripperModel("bad", 100.0, (50.0, 10.0), (20.0, 100.0), (20.0, 8.0, 38.0))


def test_the_cell_file_picks_the_real_gripper_on_the_ur5s_controller(urcap: Start) -> None:
    host = urcap("--object-at", "120")
    cell = default_cell()
    ur5 = dataclasses.replace(cell.arms["ur5"], backend=f"ur-rtde://{host}")
    real = dataclasses.replace(cell, arms={**cell.arms, "ur5": ur5})
    gripper = open_gripper(real)
    assert isinstance(gripper, RobotiqGripper) and (gripper.host, gripper.port) == (host, URCAP_PORT)
    assert gripper.model is ROBOTIQ_2F_140 and gripper.stroke == Stroke(3, 230, 140.0)
    try:
        gripper.activate()
        assert gripper.close()
        assert gripper.opening_mm == pytest.approx(140.0 * (230 - 120) / 227)
    finally:
        gripper.disconnect()
    # the 2F-85 stays a choice of the cell file, with a unit's own stops
    tools = dataclasses.replace(
        real.tools, gripper=dataclasses.replace(real.tools.gripper, model="2f-85", open_counts=4, closed_counts=228)
    )
    gripper = open_gripper(dataclasses.replace(real, tools=tools))
    assert isinstance(gripper, RobotiqGripper)
    try:
        assert gripper.model is ROBOTIQ_2F_85 and gripper.stroke == Stroke(4, 228, 85.0)
        gripper.activate()
        assert gripper.close()
        assert gripper.opening_mm == pytest.approx(85.0 * (228 - 120) / 224)
    finally:
        gripper.disconnect()
    with pytest.raises(ValueError, match="but a 2f-140 opens 140 mm"):
        RobotiqGripper(host, stroke=Stroke(stroke_mm=85.0))
