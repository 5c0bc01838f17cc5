"""The RealSense camera at its protocol boundary: frames injected into a ``pyrealsense2.software_device`` (through a
recorded bag, see ``realsense_fakes``) come out of the real pipeline and ``rs.align`` aligned to the colour image,
with the colour stream's intrinsics and depth in millimetres."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from capture.hardware import BackendUnavailable, Camera, FrameDropped
from capture.realsense import RealSenseCamera, bag_streams
from tests.capture.realsense_fakes import Pinhole, record_bag

COLOUR = Pinhole(140.0, 140.0, 79.0, 61.0, 160, 120)
DEPTH = Pinhole(100.0, 100.0, 80.0, 60.0, 160, 120)
BASELINE_M = (0.025, 0.0, 0.0)  # the depth camera 25 mm to the colour camera's right
UNITS_M = 0.000125  # the SR300's depth unit: 1/8 mm
NEAR_MM, FAR_MM = 600.0, 800.0
PATCH = (slice(40, 80), slice(60, 100))  # rows, columns of the depth image at NEAR_MM; the rest at FAR_MM


def _scene(tmp_path: Path) -> tuple[Path, np.ndarray]:
    depth = np.full((DEPTH.height, DEPTH.width), round(FAR_MM / (UNITS_M * 1000)), np.uint16)
    depth[PATCH] = round(NEAR_MM / (UNITS_M * 1000))
    rng = np.random.default_rng(4)
    colour = rng.integers(0, 255, (COLOUR.height, COLOUR.width, 3), dtype=np.uint8)
    path = tmp_path / "software.bag"
    record_bag(path, colour, depth, COLOUR, DEPTH, BASELINE_M, UNITS_M, frames=3)
    return path, colour


def _projected_patch() -> tuple[float, float, float, float]:
    """Where the near patch's outer edges land in the colour image (px): deproject with the depth intrinsics,
    shift by the baseline, project with the colour intrinsics."""
    z = NEAR_MM
    rows, cols = PATCH

    def u(col_edge: float) -> float:
        x = (col_edge - DEPTH.cx) / DEPTH.fx * z + BASELINE_M[0] * 1000
        return COLOUR.fx * x / z + COLOUR.cx

    def v(row_edge: float) -> float:
        return COLOUR.fy * ((row_edge - DEPTH.cy) / DEPTH.fy * z) / z + COLOUR.cy

    return u(cols.start - 0.5), u(cols.stop - 0.5), v(rows.start - 0.5), v(rows.stop - 0.5)


def test_software_device_frames_come_out_aligned_to_colour_in_mm(tmp_path: Path) -> None:
    path, colour = _scene(tmp_path)
    camera = RealSenseCamera(bag_streams(path), timeout_ms=1000)
    try:
        assert isinstance(camera, Camera)
        i = camera.intrinsics
        assert (i.fx, i.fy, i.cx, i.cy, i.width, i.height) == (140.0, 140.0, 79.0, 61.0, 160, 120)
        assert camera.depth_scale_mm == 1.0
        frame = camera.capture()
    finally:
        camera.close()
    np.testing.assert_array_equal(frame.colour, colour)
    assert frame.depth.dtype == np.uint16 and frame.depth.shape == (120, 160)
    near = frame.depth == NEAR_MM
    assert set(np.unique(frame.depth)) <= {0, NEAR_MM, FAR_MM}  # 1/8 mm units became whole millimetres
    u0, u1, v0, v1 = _projected_patch()
    ys, xs = np.nonzero(near)
    # the patch, 40 × 40 px in the depth image, is 56 px wide in the colour image and moved by the baseline: the
    # near pixels' centres span the projected edges (align fills every pixel a projected depth pixel touches: ±1)
    assert abs(xs.min() - u0) <= 1.0 and abs(xs.max() - u1) <= 1.0, (xs.min(), xs.max(), u0, u1)
    assert abs(ys.min() - v0) <= 1.0 and abs(ys.max() - v1) <= 1.0, (ys.min(), ys.max(), v0, v1)
    assert xs.max() - xs.min() + 1 > 50 and ys.max() - ys.min() + 1 > 50  # not the unaligned 40 × 40 patch
    centre_v, centre_u = round((v0 + v1) / 2), round((u0 + u1) / 2)
    assert frame.depth[centre_v, centre_u] == NEAR_MM
    assert frame.depth[5, 5] == FAR_MM and frame.depth[110, 150] == FAR_MM


def test_the_end_of_the_frames_is_a_dropped_frame(tmp_path: Path) -> None:
    path, _ = _scene(tmp_path)
    camera = RealSenseCamera(bag_streams(path), timeout_ms=300)
    try:
        with pytest.raises(FrameDropped, match="realsense"):
            for _ in range(10):
                camera.capture()
    finally:
        camera.close()


def test_no_recording_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(BackendUnavailable, match="no recording"):
        RealSenseCamera(bag_streams(tmp_path / "none.bag"))


def test_no_connected_camera_is_a_quick_clear_error() -> None:
    import time

    import pyrealsense2 as rs  # type: ignore[import-untyped]

    from capture.realsense import live_streams

    if len(rs.context().query_devices()):
        pytest.skip("a RealSense camera is connected here")
    start = time.monotonic()
    with pytest.raises(BackendUnavailable, match="no camera connected"):
        RealSenseCamera(live_streams())
    with pytest.raises(BackendUnavailable, match="no camera connected"):
        RealSenseCamera(live_streams(serial="123456"))
    assert time.monotonic() - start < 5.0  # not the pipeline's 15 s wait for a device
