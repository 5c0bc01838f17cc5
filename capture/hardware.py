"""The hardware capture talks to, behind two small protocols: an ``Arm`` and an RGB-D ``Camera``.

Units: millimetres and radians; poses are 4×4 ``T_base_flange`` matrices in the arm's base frame (see
:mod:`capture.kinematics`); depth images are ``uint16`` aligned to the colour image, ``depth_scale_mm`` millimetres
per unit (1.0: whole millimetres), 0 where the camera measured nothing. Backends (simulated in :mod:`capture.sim`;
ur-rtde in :mod:`capture.ur_rtde`, RealSense in :mod:`capture.realsense`) raise the errors below, never
their drivers' own.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray


class ArmError(Exception):
    """A move the arm did not make (unreachable pose, a fault); the arm stays where it was."""


class ProtectiveStop(ArmError):
    """The arm stopped itself (a collision or a limit); it moves again only after ``unlock_protective_stop``."""


class BackendUnavailable(Exception):
    """A real backend cannot be used: its driver package is not installed, or its device cannot be reached."""


class FrameDropped(Exception):
    """The camera delivered no frame this time (a timeout or a broken frame); trying again may work."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the colour image (px); the depth image is aligned to it."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def as_dict(self) -> dict[str, float]:
        return {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy, "width": self.width, "height": self.height}


@dataclass(frozen=True)
class RGBD:
    """One frame: ``colour`` (H, W, 3) RGB ``uint8`` and ``depth`` (H, W) ``uint16`` aligned to it."""

    colour: NDArray[np.uint8]
    depth: NDArray[np.uint16]


@runtime_checkable
class Arm(Protocol):
    """A six-joint arm moved by joint vectors or flange poses."""

    def move_joints(self, joints: NDArray[np.float64]) -> None:
        """Move to joint angles (rad); raises :class:`ArmError` or :class:`ProtectiveStop`."""
        ...

    def move_pose(self, T_base_flange: NDArray[np.float64]) -> None:
        """Move the flange to a pose (mm), choosing the joint solution nearest the current joints."""
        ...

    def actual_joints(self) -> NDArray[np.float64]:
        """The joint angles (rad) the arm reports now."""
        ...

    def actual_tcp_pose(self) -> NDArray[np.float64]:
        """``T_base_flange`` (mm) the arm reports now: where it is, not where it was told to go."""
        ...

    def stop(self) -> None:
        """Stop any motion now."""
        ...

    @property
    def protective_stopped(self) -> bool:
        """Whether the arm is in a protective stop."""
        ...

    def unlock_protective_stop(self) -> None:
        """Leave the protective stop (after someone made the cell safe)."""
        ...


@runtime_checkable
class Camera(Protocol):
    """An RGB-D camera delivering colour and aligned depth."""

    @property
    def intrinsics(self) -> Intrinsics: ...

    @property
    def depth_scale_mm(self) -> float:
        """Millimetres per depth unit."""
        ...

    def capture(self) -> RGBD:
        """One aligned frame; raises :class:`FrameDropped` when none came."""
        ...
