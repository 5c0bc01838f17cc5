"""The simulated cell's RGB-D camera: synth's renderer at the camera's pose, the products where the physics left
them, so perception sees what it would see in generated data.

Units: millimetres; ``T_world_cam`` in the cell's world frame (synth's: the cluttered tote's floor centre, z up),
OpenCV camera axes (x right, y down, z forward). Depth is ``uint16`` whole millimetres along the optical axis.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from capture.hardware import RGBD, Intrinsics
from labeling.records import LabelRecord
from synth.depth_noise import SR300Noise, sr300_depth

if TYPE_CHECKING:
    from synth.camera import Camera as SynthCamera
    from synth.render import Frame, Placed, SceneRenderer

PoseSource = Callable[[], Mapping[int, NDArray[np.float64]]]  # instance → T_world_obj (mm), now


class CellCamera:
    """A camera fixed in the cell (``T_world_cam``) looking at products whose poses ``poses()`` gives at each
    capture (the simulation's state). ``depth_noise`` (None: exact depth) applies synth's SR300 model, with ``rng``.
    Implements :class:`capture.hardware.Camera`; :meth:`ground_truth` gives the last frame's automatic labels."""

    def __init__(
        self,
        placed: Sequence[Placed],
        tote_mm: tuple[float, float, float],
        T_world_cam: NDArray[np.float64],
        intrinsics: Intrinsics,
        poses: PoseSource,
        rng: np.random.Generator | None = None,
        depth_noise: SR300Noise | None = None,
        light_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0),
        light_intensity: float = 3.0,
    ) -> None:
        if np.shape(T_world_cam) != (4, 4):
            raise ValueError(f"T_world_cam: expected a 4×4 matrix, got shape {np.shape(T_world_cam)}")
        self.placed = tuple(placed)
        self.tote_mm = tote_mm
        self.T_world_cam = np.asarray(T_world_cam, np.float64)
        self._intrinsics = intrinsics
        self._poses = poses
        self._rng = rng or np.random.default_rng(0)
        self._noise = depth_noise
        self._light = (light_rgb, light_intensity)
        self._renderer: SceneRenderer | None = None
        self._last: tuple[SynthCamera, Frame] | None = None

    @property
    def intrinsics(self) -> Intrinsics:
        return self._intrinsics

    @property
    def depth_scale_mm(self) -> float:
        return 1.0

    def _synth_camera(self) -> SynthCamera:
        from synth.camera import Camera

        i = self._intrinsics
        return Camera(i.fx, i.fy, i.cx, i.cy, i.width, i.height, self.T_world_cam)

    def render(self) -> Frame:
        """Colour, exact depth and synth's code image of the cell as it is now."""
        from synth.render import SceneRenderer

        if self._renderer is None:
            self._renderer = SceneRenderer(list(self.placed), self.tote_mm, *self._light)
        for instance, T in self._poses().items():
            self._renderer.set_pose(instance, T)
        cam = self._synth_camera()
        frame = self._renderer.render(cam)
        self._last = (cam, frame)
        return frame

    def capture(self) -> RGBD:
        frame = self.render()
        depth = frame.depth_mm
        if self._noise is not None:
            depth = sr300_depth(depth, frame.colour, self._rng, self._noise)
        return RGBD(frame.colour, depth)

    def ground_truth(self) -> tuple[LabelRecord, ...]:
        """synth's automatic labels (object, brand-name, barcode polygons in px, with visible fractions and reading
        directions) of the last frame :meth:`capture` or :meth:`render` made: ground-truth perception."""
        from synth.annotate import label_records

        if self._last is None or self._renderer is None:
            raise RuntimeError("ground_truth: no frame captured yet")
        cam, frame = self._last
        return label_records(self._renderer, cam, frame.code, [p.instance for p in self.placed], frame.depth_mm)

    def close(self) -> None:
        """Free the renderer's GL copies of the scene."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._last = None


def looking_down(target_mm: Sequence[float], height_mm: float, yaw_deg: float = 0.0) -> NDArray[np.float64]:
    """``T_world_cam`` of a camera ``height_mm`` above ``target_mm`` looking straight down, image x along world x
    turned by ``yaw_deg`` about z (OpenCV axes: z forward = world −z, y down = world −y at zero yaw)."""
    if not height_mm > 0:
        raise ValueError(f"height_mm: the camera must be above its target, got {height_mm}")
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    R_yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = R_yaw @ np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = np.asarray(target_mm, np.float64) + np.array([0.0, 0.0, height_mm])
    return T
