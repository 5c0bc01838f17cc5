"""Picking the tools' (and arms') backends from a cell description: simulated or real, by the backend of the arm
that carries the tool (``tools.gripper.arm``, ``tools.suction.arm``: ``"sim"`` or ``"ur-rtde://HOST"``).

Real: the gripper is :class:`robot.robotiq.RobotiqGripper` on the URCap socket of that arm's controller
(``tools.gripper.port``, its model — a 2F-140 or a 2F-85 — and stroke calibration from the file); the suction cup is
:class:`robot.vacuum.RTDEVacuum` on that controller's IO (valve output, sensor input and scaling from the file); the
arm is capture's
:class:`~capture.ur_rtde.URRTDEArm` with the file's moveJ / moveL speeds and accelerations. Simulated: the caller
passes ``sim_factory`` (the simulated cell's own tool or arm for this description); this module imports no simulation.
A real backend that cannot be reached raises :class:`~robot.hardware.BackendUnavailable`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

from capture import ur_rtde
from capture.kinematics import MODELS
from capture.ur_rtde import URRTDEArm
from robot.cell_file import SIM, CellDescription
from robot.hardware import Arm, Gripper, Suction
from robot.robotiq import RobotiqGripper, Stroke
from robot.rtde_probe import check_rtde
from robot.suction_signal import SuctionThresholds
from robot.vacuum import RTDEVacuum

T = TypeVar("T")


def _simulated(desc: CellDescription, what: str, arm: str, sim_factory: Callable[[CellDescription], T] | None) -> T:
    if sim_factory is None:
        raise ValueError(
            f"{what}: the {arm} arm's backend is {SIM!r}: pass sim_factory (the simulated cell's {what.split('.')[-1]}"
            f' for this description), or give arms.{arm}.backend = "ur-rtde://HOST" for the real one'
        )
    return sim_factory(desc)


def _host(desc: CellDescription, arm: str) -> str:
    host = desc.arms[arm].host
    if host is None:
        raise ValueError(f"arms.{arm}.backend: simulated, it has no controller to connect")
    return host


def open_gripper(desc: CellDescription, *, sim_factory: Callable[[CellDescription], Gripper] | None = None) -> Gripper:
    """The two-finger gripper of the cell: real on the URCap of ``tools.gripper.arm``'s controller, else
    ``sim_factory(desc)``. Not activated yet: call ``activate()``."""
    spec = desc.tools.gripper
    if desc.arms[spec.arm].backend == SIM:
        return _simulated(desc, "tools.gripper", spec.arm, sim_factory)
    model = spec.gripper_model
    stroke = Stroke.of(model, spec.open_counts, spec.closed_counts)
    return RobotiqGripper(_host(desc, spec.arm), spec.port, model=model, stroke=stroke)


def open_suction(
    desc: CellDescription,
    *,
    sim_factory: Callable[[CellDescription], Suction] | None = None,
    thresholds: SuctionThresholds | None = None,
    clock: Callable[[], float] = time.monotonic,
) -> Suction:
    """The suction cup of the cell: real on the IO of ``tools.suction.arm``'s controller (the valve off until
    ``vacuum_on``), else ``sim_factory(desc)``. ``thresholds`` and ``clock`` go to the real cup's signal."""
    spec = desc.tools.suction
    if desc.arms[spec.arm].backend == SIM:
        return _simulated(desc, "tools.suction", spec.arm, sim_factory)
    return RTDEVacuum(
        _host(desc, spec.arm),
        output=spec.output,
        analog_input=spec.analog_input,
        digital_input=spec.digital_input,
        volts_atmosphere=spec.volts_atmosphere,
        volts_full_vacuum=spec.volts_full_vacuum,
        thresholds=thresholds,
        clock=clock,
    )


def open_arm(desc: CellDescription, role: str, *, sim_factory: Callable[[CellDescription], Arm] | None = None) -> Arm:
    """The arm ``role`` (``"ur5"`` / ``"ur3"``): real through ur-rtde with the file's speeds and accelerations, else
    ``sim_factory(desc)``.

    A real UR5 or UR3: the arm solves its own model's inverse kinematics (:data:`capture.kinematics.MODELS`)."""
    if role not in desc.arms:
        raise ValueError(f"arms: no arm {role!r} (arms: {', '.join(desc.arms)})")
    spec = desc.arms[role]
    if spec.backend == SIM:
        return _simulated(desc, f"arms.{role}", role, sim_factory)
    m = spec.motion

    def probed(factory: Callable[[str], T]) -> Callable[[str], T]:
        # ur-rtde blocks forever, GIL held, on a peer that accepts and never answers: ask it first, with a timeout
        def make(host: str) -> T:
            check_rtde(host)
            return factory(host)

        return make

    return URRTDEArm(
        _host(desc, role),
        receive_factory=probed(ur_rtde.default_receive),
        control_factory=probed(ur_rtde.default_control),
        speed_rad_s=m.joint_speed_rad_s,
        acceleration_rad_s2=m.joint_acceleration_rad_s2,
        linear_speed_mm_s=m.linear_speed_mm_s,
        linear_acceleration_mm_s2=m.linear_acceleration_mm_s2,
        model=MODELS[spec.model],
    )
