"""A real UR arm behind the simulation's planner: every move the placement chains ask for is planned and checked
first by :class:`robot.arms.SimPathArm` (reach, joint limits, joint jumps, the table, the links against the cell's
totes and shelf) from the joints the controller reports, and only a move that passes all of it is commanded to the
controller, as the same kind of move (a joint move as moveJ to the joints the planner chose, a line as moveL).

So a trial on a real cell runs the very code of the simulated one (:mod:`robot.sim_placement`): the chains' twins
(:meth:`SimPathArm.twin`) start from the real arm's joints, and a plan refused in the simulation is refused here
before anything moves. Units: millimetres, radians; ``T_base_flange`` in the arm's DH base frame.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from capture.hardware import ArmError
from capture.kinematics import URModel, within_limits
from robot.arms import CONTACT_SPEED_MM_S, ArmSpeeds, SimPathArm, nearest_solution
from robot.hardware import PathArm
from robot.link_clearance import LinkClearance

log = logging.getLogger(__name__)

R = TypeVar("R")


class CellFault(RuntimeError):
    """The controller failed a move the planner passed (a lost connection, a protective stop, a move it did not
    complete): not a trial's failure but the cell's — the run stops with the arms stopped, the trial unjudged.
    Deliberately not an :class:`ArmError`, which the chains take as a motion the trial could not make."""


class CheckedArm(SimPathArm):
    """``real`` (a :class:`robot.hardware.PathArm`, e.g. :class:`capture.ur_rtde.URRTDEArm`) whose moves are planned
    and checked as :class:`SimPathArm` plans them (``model``, ``T_world_base``, ``min_link_z_mm``, ``clearance``)
    before the controller makes them. ``after_move`` is called after every motion (the trial's evidence samples the
    tools' signals there)."""

    def __init__(
        self,
        real: PathArm,
        model: URModel,
        T_world_base: NDArray[np.float64],
        *,
        speeds: ArmSpeeds | None = None,
        min_link_z_mm: float | None = None,
        clearance: LinkClearance | None = None,
        after_move: Callable[[], None] | None = None,
    ) -> None:
        q = np.asarray(real.actual_joints(), np.float64)
        if q.shape != (6,) or not within_limits(q, model=model):
            raise ArmError(
                f"{model.name}: the controller reports joints {np.round(np.degrees(q), 1).tolist()}°, outside the "
                f"{model.name} limits the planner knows: is it a {model.name}?"
            )
        super().__init__(model, T_world_base, q, speeds=speeds, min_link_z_mm=min_link_z_mm, clearance=clearance)
        self.real = real
        self.after_move = after_move
        # the moves made since :meth:`mark`, each as (a line?, the joints before it, the flange pose before it)
        self._trail: list[tuple[bool, NDArray[np.float64], NDArray[np.float64]]] = []

    def mark(self) -> None:
        """Forget the moves made so far: :meth:`go_home` goes back no further than here."""
        self._trail.clear()

    def go_home(self, home_joints: NDArray[np.float64]) -> None:
        """Home by a checked joint move; where the planner refuses it (an arm stopped half way into a bin), back the
        way the arm came since :meth:`mark`, one move at a time (a line back along its line, a joint move back by
        joints, each checked), trying home again after each step: no further back than it must. ``ArmError`` when
        even the way back gives out."""
        while True:
            try:
                self._joints_to(np.asarray(home_joints, np.float64))
            except ArmError as refused:
                if not self._trail:
                    raise ArmError(f"{self.model.name} cannot go home by itself: {refused}") from refused
                line, q, T = self._trail.pop()
                log.info("%s: home refused (%s); one move back", self.model.name, refused)
                if line:
                    self._line_to(T)
                else:
                    self._joints_to(q)
                continue
            self.mark()
            return

    def _real(self, move: Callable[..., object], *args: object) -> object:
        """A move on the controller; whatever it fails with is the cell's fault (:class:`CellFault`)."""
        try:
            return move(*args)
        except (ArmError, RuntimeError, OSError) as e:
            raise CellFault(f"{self.model.name}: {e}") from e

    def _sync(self) -> None:
        """The planner starts from where the controller says the arm is (an operator may have jogged it)."""
        q = np.asarray(self._real(self.real.actual_joints), np.float64)
        if q.shape != (6,) or not within_limits(q, model=self.model):
            raise CellFault(f"{self.model.name}: the controller reports joints {q.tolist()} outside the limits")
        self._joints = q

    def _moved(self) -> None:
        self._sync()
        if self.after_move is not None:
            self.after_move()

    def _step(self, line: bool, make: Callable[[], R]) -> R:
        """Make a move, noting where it started as a step of the way back (a move the planner refused is none)."""
        self._sync()
        before = (line, self._joints.copy(), SimPathArm.actual_tcp_pose(self))
        out = make()
        self._trail.append(before)
        return out

    def move_joints(self, joints: NDArray[np.float64]) -> None:
        self._step(False, lambda: self._joints_to(joints))

    def _joints_to(self, joints: NDArray[np.float64]) -> None:
        self._sync()
        self.plan_joints(joints)
        self._real(self.real.move_joints, np.asarray(joints, np.float64))
        self._moved()

    def move_pose(self, T_base_flange: NDArray[np.float64]) -> None:
        """A joint move to the solution nearest the current joints, chosen and checked here, commanded as those
        joints (the controller's own inverse kinematics could take another branch)."""
        self._sync()
        result = nearest_solution(self._pose(T_base_flange, "T_base_flange"), self._joints, model=self.model)
        if result.joints is None:
            raise ArmError(f"{self.model.name} target pose: {result.reason}")
        self.move_joints(result.joints)

    def move_linear(self, T_base_flange: NDArray[np.float64]) -> None:
        self._step(True, lambda: self._line_to(T_base_flange))

    def _line_to(self, T_base_flange: NDArray[np.float64]) -> None:
        self._sync()
        self.plan_linear(T_base_flange)
        self._real(self.real.move_linear, np.asarray(T_base_flange, np.float64))
        self._moved()

    def move_path(self, poses: Sequence[NDArray[np.float64]]) -> None:
        self._sync()
        self.plan_path(poses)
        for T in poses:  # line by line: each a step of the way back

            def line(T: NDArray[np.float64] = T) -> None:
                self._real(self.real.move_linear, np.asarray(T, np.float64))
                self._moved()

            self._step(True, line)

    def move_until_contact(self, T_base_flange: NDArray[np.float64], speed_mm_s: float = CONTACT_SPEED_MM_S) -> bool:
        """The whole line checked here, then the controller's slow line watched by its own contact detection."""
        if not speed_mm_s > 0:
            raise ValueError(f"speed_mm_s: must be > 0, got {speed_mm_s}")
        self._sync()
        self.plan_path([T_base_flange])

        def descend() -> bool:
            touched = bool(self._real(self.real.move_until_contact, np.asarray(T_base_flange, np.float64), speed_mm_s))
            self._moved()
            return touched

        return self._step(True, descend)

    def actual_joints(self) -> NDArray[np.float64]:
        return np.asarray(self._real(self.real.actual_joints), np.float64)

    def actual_tcp_pose(self) -> NDArray[np.float64]:
        self._sync()
        return super().actual_tcp_pose()

    def twin(self) -> SimPathArm:
        self._sync()
        return super().twin()

    def stop(self) -> None:
        self.real.stop()

    def teleport(self, joints: NDArray[np.float64] | Sequence[float]) -> None:
        raise ArmError(f"{self.model.name}: a real arm is not put anywhere; it is moved (or jogged by an operator)")

    @property
    def protective_stopped(self) -> bool:
        return bool(self.real.protective_stopped)

    def unlock_protective_stop(self) -> None:
        self.real.unlock_protective_stop()
