"""Picking the real backends by name, as the command line gives them: ``--arm ur-rtde://HOST`` and ``--camera
realsense`` (the connected camera), ``realsense:SERIAL`` (one of several) or ``realsense:FILE.bag`` (a recording
played back). A missing driver package or an unreachable device raises
:class:`~capture.hardware.BackendUnavailable` with a message that says which and what to do.
"""

from __future__ import annotations

import re
from pathlib import Path

from capture.realsense import RealSenseCamera, bag_streams, live_streams
from capture.ur_rtde import URRTDEArm

ARM_SCHEME = "ur-rtde://"
_HOST = re.compile(r"^[A-Za-z0-9]([A-Za-z0-9.-]{0,251}[A-Za-z0-9])?$")


def arm_host(spec: str) -> str:
    """The host of ``ur-rtde://HOST`` (a name or an IPv4 address), or ValueError saying what was expected."""
    if not spec.startswith(ARM_SCHEME):
        raise ValueError(f"expected {ARM_SCHEME}HOST (the UR controller's address), got {spec!r}")
    host = spec[len(ARM_SCHEME) :].rstrip("/")
    if not _HOST.match(host):
        raise ValueError(f"{host!r} is no host name or IPv4 address")
    return host


def open_arm(spec: str) -> URRTDEArm:
    """Connect the arm named ``ur-rtde://HOST`` (receive, control; the dashboard when a protective stop is
    unlocked)."""
    return URRTDEArm(arm_host(spec))


def camera_spec(spec: str) -> str:
    """What follows ``realsense`` in ``realsense``, ``realsense:SERIAL`` or ``realsense:FILE.bag`` ('' for the
    connected camera), or ValueError saying what was expected."""
    name, _, detail = spec.partition(":")
    if name != "realsense":
        raise ValueError(f"expected realsense, realsense:SERIAL or realsense:FILE.bag, got {spec!r}")
    return detail


def open_camera(spec: str) -> RealSenseCamera:
    """Open the camera named ``realsense``, ``realsense:SERIAL`` or ``realsense:FILE.bag``."""
    detail = camera_spec(spec)
    if detail.endswith(".bag"):
        return RealSenseCamera(bag_streams(Path(detail)))
    return RealSenseCamera(live_streams(serial=detail or None))
