"""The real wrist camera: an Intel RealSense (the paper's SR300) through ``pyrealsense2`` (pinned to 2.54.2.5684, the
last release with SR300 support), depth aligned to colour by librealsense's own ``rs.align``.

The streams come from an injected factory: :func:`live_streams` opens the camera (``rs.pipeline`` with colour and
depth enabled), :func:`bag_streams` plays a recorded ``.bag`` through the same pipeline. Tests record frames they
inject into an ``rs.software_device`` with known intrinsics and extrinsics into a bag and play it back, so the real
pipeline and align code run on them (``tests/capture/realsense_fakes.py``: pyrealsense2 2.54's software frames
carry no depth units of their own, a recorded bag does).

Units and frames: colour (H, W, 3) RGB ``uint8``; depth (H, W) ``uint16`` in **millimetres** in the colour camera's
pixel grid (0: no depth), converted from the device's units (the SR300's are 1/8 mm); intrinsics are the colour
stream's pinhole parameters (px) from its stream profile. Distortion coefficients are not applied (the
``Intrinsics`` model is a pinhole); non-zero ones are logged once.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from capture.hardware import RGBD, BackendUnavailable, FrameDropped, Intrinsics

log = logging.getLogger(__name__)
PACKAGE_HINT = "pip install pyrealsense2==2.54.2.5684 (or scripts/bootstrap; needs libusb-1.0-0)"


def _rs() -> Any:
    try:
        import pyrealsense2 as rs  # type: ignore[import-untyped]
    except ImportError as exc:
        raise BackendUnavailable(f"realsense: the driver package is not installed ({exc}); {PACKAGE_HINT}") from None
    return rs


@dataclass(frozen=True)
class Streams:
    """A started ``rs.pipeline`` and its ``rs.pipeline_profile``."""

    pipeline: Any
    profile: Any


StreamsFactory = Callable[[], Streams]


def live_streams(width: int = 640, height: int = 480, fps: int = 30, serial: str | None = None) -> StreamsFactory:
    """Open the connected camera (or the one of ``serial``): colour RGB8 and depth Z16 at ``width`` × ``height``."""

    def open_live() -> Streams:
        rs = _rs()
        # asked first: a pipeline started with no camera there waits 15 s before it says so
        serials = [d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()]
        if not serials:
            raise BackendUnavailable("realsense: no camera connected (is it plugged in, and allowed by udev?)")
        if serial and serial not in serials:
            raise BackendUnavailable(f"realsense: no camera of serial {serial} (connected: {', '.join(serials)})")
        config = rs.config()
        if serial:
            config.enable_device(serial)
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(config)
        except RuntimeError as exc:
            raise BackendUnavailable(f"realsense: no camera to open ({exc})") from None
        return Streams(pipeline, profile)

    return open_live


def bag_streams(path: Path) -> StreamsFactory:
    """Play a recorded ``.bag`` once, frame by frame (not in real time, so none is skipped)."""

    def open_bag() -> Streams:
        rs = _rs()
        if not path.is_file():
            raise BackendUnavailable(f"realsense: no recording at {path}")
        config = rs.config()
        config.enable_device_from_file(str(path), repeat_playback=False)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(config)
        except RuntimeError as exc:
            raise BackendUnavailable(f"realsense: cannot play {path} ({exc})") from None
        profile.get_device().as_playback().set_real_time(False)
        return Streams(pipeline, profile)

    return open_bag


class RealSenseCamera:
    """A :class:`~capture.hardware.Camera` on a RealSense pipeline: each capture waits up to ``timeout_ms`` for a
    frame set, aligns its depth to the colour image and converts it to millimetres."""

    def __init__(self, open_streams: StreamsFactory | None = None, timeout_ms: int = 2000) -> None:
        rs = _rs()
        self._rs, self.timeout_ms = rs, timeout_ms
        self._streams = (open_streams or live_streams())()
        self._align = rs.align(rs.stream.color)
        colour = self._streams.profile.get_stream(rs.stream.color).as_video_stream_profile()
        i = colour.get_intrinsics()
        self._intrinsics = Intrinsics(float(i.fx), float(i.fy), float(i.ppx), float(i.ppy), int(i.width), int(i.height))
        if any(abs(c) > 1e-9 for c in i.coeffs):
            log.warning("realsense: the colour stream's distortion (%s %s) is not applied", i.model, list(i.coeffs))

    @property
    def intrinsics(self) -> Intrinsics:
        return self._intrinsics

    @property
    def depth_scale_mm(self) -> float:
        return 1.0  # converted to whole millimetres in capture()

    def capture(self) -> RGBD:
        rs = self._rs
        try:
            frames = self._streams.pipeline.wait_for_frames(self.timeout_ms)
        except RuntimeError as exc:
            raise FrameDropped(f"realsense: {exc}") from None
        aligned = self._align.process(frames)
        colour, depth = aligned.get_color_frame(), aligned.get_depth_frame()
        if not colour or not depth:
            raise FrameDropped("realsense: a frame set without colour or depth")
        units_m = float(depth.get_units())
        if units_m <= 0:
            raise FrameDropped("realsense: a depth frame without depth units")
        rgb = np.asanyarray(colour.get_data())
        fmt = colour.get_profile().format()
        if fmt == rs.format.bgr8:
            rgb = rgb[..., ::-1]
        elif fmt != rs.format.rgb8:
            raise FrameDropped(f"realsense: colour format {fmt} (RGB8 or BGR8 expected)")
        return RGBD(np.ascontiguousarray(rgb, np.uint8), self._millimetres(np.asanyarray(depth.get_data()), units_m))

    @staticmethod
    def _millimetres(raw: NDArray[np.uint16], units_m: float) -> NDArray[np.uint16]:
        mm = np.rint(raw.astype(np.float64) * (units_m * 1000.0))
        return np.clip(mm, 0, np.iinfo(np.uint16).max).astype(np.uint16)

    def close(self) -> None:
        try:
            self._streams.pipeline.stop()
        except RuntimeError as exc:
            log.warning("realsense: stop: %s", exc)
