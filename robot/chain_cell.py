"""What the placement chains (:mod:`robot.sim_trial_object`, :mod:`robot.sim_suction_chain`,
:mod:`robot.sim_placement`) ask of a cell, its camera and its evidence: one definition that the simulated cell
(:class:`robot.sim_cell.SimCell`) and the real one (:class:`robot.real_cell.RealCell`) both meet, so a trial runs
the same code in either.

The arms are :class:`robot.arms.SimPathArm` in both: in the simulation they drive the physics, on a real cell
(:class:`robot.real_arm.CheckedArm`) every move is planned and checked by the same code and then commanded to the
controller. Units: millimetres, seconds; ``T_world_*`` in the cell's world frame.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from capture.hardware import RGBD, Intrinsics
from robot.arms import SimPathArm
from robot.hardware import Gripper, Suction
from robot.sim_model import SimCellLayout


class HasSlug(Protocol):
    """A product instance of the cell: which catalog product it is."""

    @property
    def slug(self) -> str: ...


class ChainGripper(Gripper, Protocol):
    """The two-finger gripper as the chains use it: opened to a width for the release."""

    def move_to_mm(self, opening_mm: float, speed: float = 1.0, force: float = 0.5) -> object: ...


class ChainSuction(Suction, Protocol):
    """The suction cup as the chains use it: told the product it meets (its calibrated thresholds), asked whether
    its valve is open."""

    def expect(self, slug: str | None) -> None: ...

    @property
    def vacuum(self) -> bool: ...


class ChainCell(Protocol):
    """A dual-arm placement cell: the UR5 with the gripper, the UR3 with the suction cup, their layout."""

    @property
    def layout(self) -> SimCellLayout: ...

    @property
    def ur5(self) -> SimPathArm: ...

    @property
    def ur3(self) -> SimPathArm: ...

    @property
    def gripper(self) -> ChainGripper: ...

    @property
    def suction(self) -> ChainSuction: ...

    @property
    def products(self) -> Mapping[int, HasSlug]: ...

    @property
    def time_s(self) -> float:
        """Seconds since the cell started (simulated or wall)."""
        ...

    def wait(self, seconds: float) -> None:
        """Let ``seconds`` pass with the arms standing."""
        ...

    def held_by(self, tool: str) -> frozenset[int]:
        """The instances the tool (``"gripper"``, ``"suction"``) holds now, where the cell can tell (the
        simulation's contacts; a real cell cannot: empty)."""
        ...

    def object_poses(self) -> Mapping[int, NDArray[np.float64]]:
        """Each instance's ``T_world_obj`` (mm) as the cell knows it: the physics' now, a real cell's as laid out."""
        ...

    def T_world_tcp(self, tool: str) -> NDArray[np.float64]:  # noqa: N802 (frames in names)
        ...

    def flange_for(self, tool: str, T_world_tcp: NDArray[np.float64]) -> NDArray[np.float64]: ...


class ChainCamera(Protocol):
    """The camera the chains look through: the fixed one over the cluttered tote at :attr:`T_world_cam`, which a
    chain may point elsewhere (the view of the uncluttered tote) and back."""

    T_world_cam: NDArray[np.float64]

    @property
    def intrinsics(self) -> Intrinsics: ...

    def capture(self) -> RGBD: ...

    def close(self) -> None: ...


class Evidence(Protocol):
    """What a trial's record says of it, kept apart from what the machine believes: whether each pick stage's tool
    held the object from its lift (:meth:`start`) to its release (:meth:`stop`), sensor traces, key frames."""

    instance: int
    keyframes: dict[str, bytes]

    def start(self, stage: str) -> None: ...

    def stop(self, stage: str) -> None: ...

    def keyframe(self, moment: str) -> None: ...

    def stage_held(self, stage: str) -> bool: ...

    def lost_at_s(self, stage: str) -> float | None:
        """When the stage's tool lost the object (the cell's seconds), None where it did not."""
        ...

    def traces_json(self) -> dict[str, list[list[float]]]: ...
