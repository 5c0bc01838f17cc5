"""A RealSense stand-in at the protocol boundary: frames injected into a ``pyrealsense2.software_device`` with the
intrinsics, extrinsics and depth units chosen here, recorded by librealsense's own recorder into a ``.bag`` that
:func:`capture.realsense.bag_streams` plays through the real pipeline (and ``rs.align``).

Why a bag: pyrealsense2 2.54 (the SR300's last release) cannot set a software frame's depth units from Python, so
frames straight off the software device carry none and align has nothing to scale by; the recorder stores the
sensor's depth-units option with the frames, and playback hands it to them, as a real device does.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyrealsense2 as rs  # type: ignore[import-untyped]
from numpy.typing import NDArray


@dataclass(frozen=True)
class Pinhole:
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def rs(self) -> rs.intrinsics:
        i = rs.intrinsics()
        i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = self.width, self.height, self.fx, self.fy, self.cx, self.cy
        i.model = rs.distortion.none
        i.coeffs = [0.0] * 5
        return i


def _stream(kind: rs.stream, uid: int, fmt: rs.format, bpp: int, pinhole: Pinhole) -> rs.video_stream:
    s = rs.video_stream()
    s.type, s.index, s.uid, s.fmt, s.bpp, s.fps = kind, 0, uid, fmt, bpp, 30
    s.width, s.height, s.intrinsics = pinhole.width, pinhole.height, pinhole.rs()
    return s


def record_bag(
    path: Path,
    colour: NDArray[np.uint8],
    depth_raw: NDArray[np.uint16],
    colour_pinhole: Pinhole,
    depth_pinhole: Pinhole,
    depth_to_colour_m: tuple[float, float, float],
    depth_units_m: float,
    frames: int = 3,
) -> None:
    """Record ``frames`` identical frame pairs: colour (RGB8) and depth (Z16, ``depth_units_m`` metres a unit)
    with the depth camera at ``depth_to_colour_m`` (metres, no rotation) in the colour camera's frame."""
    device = rs.software_device()
    device.register_info(rs.camera_info.name, "textpnp software SR300")
    device.register_info(rs.camera_info.serial_number, "0000")
    depth_sensor, colour_sensor = device.add_sensor("Depth"), device.add_sensor("Color")
    depth_sensor.add_read_only_option(rs.option.depth_units, depth_units_m)
    depth_profile = depth_sensor.add_video_stream(_stream(rs.stream.depth, 0, rs.format.z16, 2, depth_pinhole))
    colour_profile = colour_sensor.add_video_stream(_stream(rs.stream.color, 1, rs.format.rgb8, 3, colour_pinhole))
    extrinsics = rs.extrinsics()
    extrinsics.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    extrinsics.translation = list(depth_to_colour_m)
    depth_profile.register_extrinsics_to(colour_profile, extrinsics)
    _record(device, path, depth_sensor, colour_sensor, depth_profile, colour_profile, depth_raw, colour, frames)


def _record(
    device: rs.software_device,
    path: Path,
    depth_sensor: rs.software_sensor,
    colour_sensor: rs.software_sensor,
    depth_profile: rs.stream_profile,
    colour_profile: rs.stream_profile,
    depth_raw: NDArray[np.uint16],
    colour: NDArray[np.uint8],
    frames: int,
) -> None:
    # the recorder writes its index when the last reference to it goes: keep every one inside this function
    recorder = rs.recorder(str(path), device)
    sensors = recorder.query_sensors()
    for sensor in sensors:
        sensor.open(sensor.get_stream_profiles()[0])
        sensor.start(lambda frame: None)
    pixels = {"depth": depth_raw.tobytes(), "colour": colour.tobytes()}
    for n in range(frames):
        for sensor, profile, data, bpp, width in (
            (depth_sensor, depth_profile, pixels["depth"], 2, depth_raw.shape[1]),
            (colour_sensor, colour_profile, pixels["colour"], 3, colour.shape[1]),
        ):
            frame = rs.software_video_frame()
            frame.pixels, frame.stride, frame.bpp = data, width * bpp, bpp
            frame.timestamp, frame.domain, frame.frame_number = n * 33.3, rs.timestamp_domain.hardware_clock, n
            frame.profile = profile.as_video_stream_profile()
            sensor.on_video_frame(frame)
        time.sleep(0.02)
    for sensor in sensors:
        sensor.stop()
        sensor.close()
