"""The real arm: a UR5 (CB3) driven through SDU Robotics' ``ur-rtde`` (``rtde_control.RTDEControlInterface``
moveJ / moveL / stopJ, ``rtde_receive.RTDEReceiveInterface`` getActualTCPPose / getActualQ /
isProtectiveStopped, ``dashboard_client.DashboardClient`` to unlock a protective stop).

The three interfaces come from injected factories (``host → interface``), so tests drive the arm with fakes at
the protocol boundary: the receive side against a fake RTDE peer in another process (``tests/capture/
fake_rtde.py``, the real ``RTDEReceiveInterface`` connected to it), the control side with an object that answers
moveJ like the controller. ``ur-rtde`` is imported only by the default factories.

Frames and units: the controller reports and takes poses in its base frame (the DH base of
:mod:`capture.kinematics`) as ``[x, y, z, rx, ry, rz]`` in metres and a rotation vector (rad); this module speaks
millimetres and 4×4 matrices. The controller's TCP must be the flange (TCP offset zero): the arm sets it so when it
gets a control interface, so that ``getActualTCPPose`` is ``T_base_flange``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from capture.hardware import ArmError, BackendUnavailable, ProtectiveStop
from capture.kinematics import UR5, URModel, nearest_solution, pose_from_vector, vector_from_pose, within_limits

log = logging.getLogger(__name__)

# what the receive interface asks the controller to stream (RTDE output recipe), no more
RECEIVE_VARIABLES = [
    "timestamp",
    "actual_q",
    "actual_TCP_pose",
    "robot_mode",
    "safety_mode",
    "safety_status_bits",
    "runtime_state",
]
JOINT_SPEED_RAD_S = 0.5  # a sixth of the UR5's joint speed limit: slow enough near the tote and a person
JOINT_ACCELERATION_RAD_S2 = 0.8
CONTACT_STOP_M_S2 = 2.0  # the tool's deceleration when a descent meets resistance (m/s²)
CONTACT_POLL_S = 0.002  # how often the contact detection is read (the controller's 500 Hz)
PACKAGE_HINT = "pip install ur-rtde==1.6.5 (or scripts/bootstrap)"


class ReceiveInterface(Protocol):
    """What this module reads of ``rtde_receive.RTDEReceiveInterface``."""

    def getActualTCPPose(self) -> list[float]: ...  # noqa: N802 (ur-rtde's names)

    def getActualQ(self) -> list[float]: ...  # noqa: N802 (ur-rtde's names)

    def isProtectiveStopped(self) -> bool: ...  # noqa: N802 (ur-rtde's names)

    def isConnected(self) -> bool: ...  # noqa: N802 (ur-rtde's names)

    def disconnect(self) -> None: ...


class ControlInterface(Protocol):
    """What this module uses of ``rtde_control.RTDEControlInterface``."""

    def moveJ(self, q: list[float], speed: float, acceleration: float) -> bool: ...  # noqa: N802 (ur-rtde's names)

    def moveL(  # noqa: N802 (ur-rtde's names)
        self, pose: list[float], speed: float, acceleration: float, asynchronous: bool = False
    ) -> bool: ...

    def stopJ(self, a: float) -> None: ...  # noqa: N802 (ur-rtde's names)

    def stopL(self, a: float) -> None: ...  # noqa: N802 (ur-rtde's names)

    def getAsyncOperationProgress(self) -> int: ...  # noqa: N802 (ur-rtde's names)

    def startContactDetection(self, direction: list[float]) -> bool: ...  # noqa: N802 (ur-rtde's names)

    def readContactDetection(self) -> bool: ...  # noqa: N802 (ur-rtde's names)

    def stopContactDetection(self) -> bool: ...  # noqa: N802 (ur-rtde's names)

    def setTcp(self, tcp_offset: list[float]) -> bool: ...  # noqa: N802 (ur-rtde's names)

    def disconnect(self) -> None: ...


class DashboardInterface(Protocol):
    """What this module uses of ``dashboard_client.DashboardClient``."""

    def connect(self) -> None: ...

    def closeSafetyPopup(self) -> None: ...  # noqa: N802 (ur-rtde's names)

    def unlockProtectiveStop(self) -> None: ...  # noqa: N802 (ur-rtde's names)


def _driver(module: str) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise BackendUnavailable(f"ur-rtde: the driver package is not installed ({exc}); {PACKAGE_HINT}") from None


def default_receive(host: str) -> ReceiveInterface:
    receive: ReceiveInterface = _driver("rtde_receive").RTDEReceiveInterface(host, -1.0, RECEIVE_VARIABLES)
    return receive


def default_control(host: str) -> ControlInterface:
    control: ControlInterface = _driver("rtde_control").RTDEControlInterface(host)
    return control


def default_dashboard(host: str) -> DashboardInterface:
    dashboard: DashboardInterface = _driver("dashboard_client").DashboardClient(host)
    return dashboard


def _connect(factory: Callable[[str], Any], host: str, what: str) -> Any:
    try:
        return factory(host)
    except BackendUnavailable:
        raise
    except (RuntimeError, OSError) as exc:
        raise BackendUnavailable(f"ur-rtde://{host}: cannot connect the {what} interface ({exc})") from None


class URRTDEArm:
    """An :class:`~capture.hardware.Arm` on a UR controller.

    ``move_pose`` solves the inverse kinematics itself (the solution within the joint limits nearest the arm's
    actual joints, as the plan chose it) and moves there with moveJ; ``move_linear`` moves the flange in a
    straight line (moveL), ``move_path`` through several poses, every one solved before the first moves.
    ``model``: the arm's kinematics (the UR5, or the UR3 of the placement cell). ``control_factory`` None gives an arm
    that reads its state but refuses to move."""

    def __init__(
        self,
        host: str,
        *,
        receive_factory: Callable[[str], ReceiveInterface] = default_receive,
        control_factory: Callable[[str], ControlInterface] | None = default_control,
        dashboard_factory: Callable[[str], DashboardInterface] | None = default_dashboard,
        speed_rad_s: float = JOINT_SPEED_RAD_S,
        acceleration_rad_s2: float = JOINT_ACCELERATION_RAD_S2,
        linear_speed_mm_s: float = 100.0,
        linear_acceleration_mm_s2: float = 300.0,
        first_state_s: float = 2.0,
        model: URModel = UR5,
    ) -> None:
        self.host = host
        self.model = model
        self.speed, self.acceleration = speed_rad_s, acceleration_rad_s2
        self.linear_speed, self.linear_acceleration = linear_speed_mm_s / 1000.0, linear_acceleration_mm_s2 / 1000.0
        self._receive: ReceiveInterface = _connect(receive_factory, host, "receive")
        self._first_state(first_state_s)
        self._control: ControlInterface | None = None
        if control_factory is not None:
            self._control = _connect(control_factory, host, "control")
            if not self._control.setTcp([0.0] * 6):
                raise BackendUnavailable(f"ur-rtde://{host}: the controller refused a zero TCP offset")
        self._dashboard_factory = dashboard_factory

    def _first_state(self, timeout_s: float) -> None:
        """Wait for the controller's first data package (the receive interface starts streaming in the background)."""
        deadline = time.monotonic() + timeout_s
        while len(self._receive.getActualQ()) != 6:
            if time.monotonic() > deadline:
                raise BackendUnavailable(f"ur-rtde://{self.host}: connected, but no robot state in {timeout_s:g} s")
            time.sleep(0.005)

    def close(self) -> None:
        """Disconnect every interface."""
        for interface in (self._control, self._receive):
            if interface is not None:
                try:
                    interface.disconnect()
                except (RuntimeError, OSError) as exc:
                    log.warning("ur-rtde://%s: disconnect: %s", self.host, exc)

    def _controlled(self) -> ControlInterface:
        if self._control is None:
            raise ArmError(f"ur-rtde://{self.host}: opened without a control interface, it cannot move")
        return self._control

    def _after(self, ok: bool, what: str) -> None:
        if ok:
            return
        if self.protective_stopped:
            raise ProtectiveStop(f"{what}: the arm is in a protective stop")
        raise ArmError(f"{what}: the controller did not complete the move")

    def move_joints(self, joints: NDArray[np.float64]) -> None:
        q = np.asarray(joints, np.float64)
        if q.shape != (6,) or not within_limits(q, model=self.model):
            raise ArmError(f"joints: {np.round(np.degrees(q), 1).tolist()}° are outside the joint limits")
        control = self._controlled()
        if self.protective_stopped:
            raise ProtectiveStop("the arm is in a protective stop: unlock it first")
        try:
            ok = control.moveJ(q.tolist(), self.speed, self.acceleration)
        except RuntimeError as exc:
            raise ArmError(f"moveJ: {exc}") from None
        self._after(ok, "moveJ")

    def move_pose(self, T_base_flange: NDArray[np.float64]) -> None:
        result = nearest_solution(np.asarray(T_base_flange, np.float64), self.actual_joints(), model=self.model)
        if result.joints is None:
            raise ArmError(result.reason or "unreachable pose")
        self.move_joints(result.joints)

    def move_path(self, poses: Sequence[NDArray[np.float64]]) -> None:
        """Move the flange through ``T_base_flange`` waypoints (mm) by moveL, each solved by inverse kinematics
        from the last within the limits before the first motion (an ``ArmError`` naming the waypoint otherwise);
        the controller interpolates the lines between them."""
        q = self.actual_joints()
        for i, T in enumerate(poses):
            result = nearest_solution(np.asarray(T, np.float64), q, model=self.model)
            if result.joints is None:
                raise ArmError(f"waypoint {i}: {result.reason or 'unreachable pose'}; the arm did not move")
            q = result.joints
        for T in poses:
            self.move_linear(T)

    def move_linear(self, T_base_flange: NDArray[np.float64]) -> None:
        """Move the flange along a straight line to ``T_base_flange`` (mm)."""
        control = self._controlled()
        if self.protective_stopped:
            raise ProtectiveStop("the arm is in a protective stop: unlock it first")
        try:
            ok = control.moveL(vector_from_pose(T_base_flange), self.linear_speed, self.linear_acceleration)
        except RuntimeError as exc:
            raise ArmError(f"moveL: {exc}") from None
        self._after(ok, "moveL")

    def move_until_contact(self, T_base_flange: NDArray[np.float64], speed_mm_s: float = 40.0) -> bool:
        """A slow moveL toward ``T_base_flange`` (mm) watched by the controller's contact detection in the line's
        direction (``startContactDetection``, the e-Series' force sensing): stopped (``stopL``) where the tool
        meets resistance. Returns whether it did before the pose."""
        if not speed_mm_s > 0:
            raise ValueError(f"speed_mm_s: must be > 0, got {speed_mm_s}")
        control = self._controlled()
        if self.protective_stopped:
            raise ProtectiveStop("the arm is in a protective stop: unlock it first")
        target = np.asarray(T_base_flange, np.float64)
        line = target[:3, 3] - self.actual_tcp_pose()[:3, 3]
        length = float(np.linalg.norm(line))
        if length < 1e-6:
            return False
        direction = [float(v) for v in line / length] + [0.0, 0.0, 0.0]
        try:
            before = control.getAsyncOperationProgress()
            if not control.startContactDetection(direction):
                raise ArmError(f"ur-rtde://{self.host}: the controller refused contact detection")
            try:
                self._after(
                    control.moveL(vector_from_pose(target), speed_mm_s / 1000.0, self.linear_acceleration, True),
                    "moveL until contact",
                )
                try:
                    while True:
                        if control.readContactDetection():
                            control.stopL(CONTACT_STOP_M_S2)
                            return True
                        progress = control.getAsyncOperationProgress()
                        if progress < 0 and progress != before:  # the line ran to its end
                            return bool(control.readContactDetection())
                        time.sleep(CONTACT_POLL_S)
                except BaseException:
                    # interrupted while the line runs on its own on the controller: nothing would watch it
                    control.stopL(CONTACT_STOP_M_S2)
                    raise
            finally:
                control.stopContactDetection()
        except RuntimeError as exc:
            raise ArmError(f"moveL until contact: {exc}") from None

    def actual_joints(self) -> NDArray[np.float64]:
        try:
            q = np.asarray(self._receive.getActualQ(), np.float64)
        except RuntimeError as exc:
            raise ArmError(f"ur-rtde://{self.host}: getActualQ: {exc}") from None
        if q.shape != (6,):
            raise ArmError(f"ur-rtde://{self.host}: getActualQ gave {q.tolist()} (no state received yet?)")
        return q

    def actual_tcp_pose(self) -> NDArray[np.float64]:
        try:
            return pose_from_vector(self._receive.getActualTCPPose())
        except ValueError as exc:
            raise ArmError(f"ur-rtde://{self.host}: getActualTCPPose: {exc}") from None

    def stop(self) -> None:
        if self._control is not None:
            self._control.stopJ(2.0)

    @property
    def protective_stopped(self) -> bool:
        return bool(self._receive.isProtectiveStopped())

    def unlock_protective_stop(self) -> None:
        """Unlock through the dashboard server (the controller refuses within 5 s of the stop)."""
        if self._dashboard_factory is None:
            raise ArmError(f"ur-rtde://{self.host}: no dashboard interface to unlock the protective stop")
        dashboard = _connect(self._dashboard_factory, self.host, "dashboard")
        dashboard.connect()
        dashboard.closeSafetyPopup()
        dashboard.unlockProtectiveStop()
        reupload = getattr(self._control, "reuploadScript", None)  # the stop ended the control script
        if callable(reupload):
            reupload()
