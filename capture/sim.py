"""The simulated cell: a UR5 from its kinematics and a wrist camera rendering a synth scene from the pose the arm
actually reached.

Units: millimetres and radians; ``T_base_*`` in the arm's base frame, the scene in synth's world frame (the tote
frame, see :mod:`capture.cell`). All randomness (pose noise, depth noise, dropped frames) comes from the
``numpy.random.Generator`` passed in, so a seeded run repeats exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from capture.cell import Cell
from capture.hardware import RGBD, Arm, ArmError, FrameDropped, Intrinsics, ProtectiveStop
from capture.kinematics import forward_kinematics, nearest_solution, rotation_from_axis_angle, within_limits
from labeling.records import LabelRecord, ObjectRecord
from labeling.vocabulary import BrandFacing
from synth.depth_noise import SR300Noise, sr300_depth

if TYPE_CHECKING:
    from synth.camera import Camera as SynthCamera
    from synth.generate import CatalogProduct
    from synth.render import Frame, Placed, SceneRenderer


class SimArm:
    """A UR5 that moves at once. After each move its actual pose is the commanded one perturbed by a random rigid
    motion (``pose_noise_mm`` translation σ per axis, ``pose_noise_deg`` rotation σ per axis), as a real arm's
    repeatability and calibration leave it; it reports that actual pose. ``protective_stop_on_moves`` lists the
    move numbers (0-based, counting every move asked) that end in a protective stop instead."""

    def __init__(
        self,
        home_joints: NDArray[np.float64],
        rng: np.random.Generator | None = None,
        pose_noise_mm: float = 0.0,
        pose_noise_deg: float = 0.0,
        protective_stop_on_moves: frozenset[int] = frozenset(),
    ) -> None:
        if not within_limits(home_joints):
            raise ValueError("home_joints: outside the joint limits")
        self._joints = np.array(home_joints, np.float64)
        self._rng = rng or np.random.default_rng(0)
        self._noise_mm, self._noise_rad = pose_noise_mm, math.radians(pose_noise_deg)
        self._stops = protective_stop_on_moves
        self._moves = 0
        self._stopped = False
        self._offset = np.eye(4)  # actual pose = FK(joints) @ offset

    def move_joints(self, joints: NDArray[np.float64]) -> None:
        q = np.asarray(joints, np.float64)
        if q.shape != (6,) or not within_limits(q):
            raise ArmError(f"joints: {np.round(np.degrees(q), 1).tolist()}° are outside the joint limits")
        self._move(q)

    def move_pose(self, T_base_flange: NDArray[np.float64]) -> None:
        result = nearest_solution(np.asarray(T_base_flange, np.float64), self._joints)
        if result.joints is None:
            raise ArmError(result.reason or "unreachable pose")
        self._move(result.joints)

    def _move(self, q: NDArray[np.float64]) -> None:
        if self._stopped:
            raise ProtectiveStop("the arm is in a protective stop: unlock it first")
        number = self._moves
        self._moves += 1
        if number in self._stops:
            self._stopped = True  # stopped on the way: it stays where it was
            raise ProtectiveStop(f"protective stop during move {number}")
        self._joints = q.copy()
        offset = np.eye(4)
        if self._noise_mm or self._noise_rad:
            offset[:3, :3] = rotation_from_axis_angle(self._rng.normal(0.0, self._noise_rad, 3))
            offset[:3, 3] = self._rng.normal(0.0, self._noise_mm, 3)
        self._offset = offset

    def actual_joints(self) -> NDArray[np.float64]:
        return self._joints.copy()

    def actual_tcp_pose(self) -> NDArray[np.float64]:
        return forward_kinematics(self._joints) @ self._offset

    def stop(self) -> None:
        """Nothing is moving between calls of a simulated arm."""

    @property
    def protective_stopped(self) -> bool:
        return self._stopped

    def unlock_protective_stop(self) -> None:
        self._stopped = False


@dataclass(frozen=True)
class SimScene:
    """What the simulated camera sees: products placed in synth's world frame (mm), the tote (inner size, mm), the
    light."""

    placed: tuple[Placed, ...]
    tote_mm: tuple[float, float, float]
    light_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)
    light_intensity: float = 3.0


class SimCamera:
    """The wrist camera of the simulated cell: renders ``scene`` from ``T_world_cam = T_tote_base ·
    arm.actual_tcp_pose() · T_flange_cam``. ``depth_noise`` (None: exact depth) applies the SR300 model of
    :mod:`synth.depth_noise`; ``drop_rate`` is the probability that a capture delivers no frame."""

    def __init__(
        self,
        scene: SimScene,
        arm: Arm,
        cell: Cell,
        rng: np.random.Generator | None = None,
        depth_noise: SR300Noise | None = None,
        drop_rate: float = 0.0,
    ) -> None:
        if not 0.0 <= drop_rate < 1.0:
            raise ValueError(f"drop_rate: must be in [0, 1), got {drop_rate}")
        self.scene, self.arm, self.cell = scene, arm, cell
        self._rng = rng or np.random.default_rng(0)
        self._noise, self._drop = depth_noise, drop_rate
        self._renderer: SceneRenderer | None = None
        self._last: tuple[SynthCamera, Frame] | None = None
        i = cell.intrinsics
        self._intrinsics = Intrinsics(i["fx"], i["fy"], i["cx"], i["cy"], int(i["width"]), int(i["height"]))

    @property
    def intrinsics(self) -> Intrinsics:
        return self._intrinsics

    @property
    def depth_scale_mm(self) -> float:
        return 1.0

    def T_world_cam(self) -> NDArray[np.float64]:  # noqa: N802 (frames in names)
        """Where the camera is now, in the scene's (tote) frame (mm)."""
        return np.asarray(np.linalg.inv(self.cell.T_base_tote) @ self.arm.actual_tcp_pose() @ self.cell.T_flange_cam)

    def capture(self) -> RGBD:
        from synth.camera import Camera
        from synth.render import SceneRenderer

        if self._drop and self._rng.random() < self._drop:
            raise FrameDropped("simulated dropped frame")
        if self._renderer is None:
            s = self.scene
            self._renderer = SceneRenderer(list(s.placed), s.tote_mm, s.light_rgb, s.light_intensity)
        i = self._intrinsics
        cam = Camera(i.fx, i.fy, i.cx, i.cy, i.width, i.height, self.T_world_cam())
        frame = self._renderer.render(cam)
        self._last = (cam, frame)
        depth = frame.depth_mm
        if self._noise is not None:
            depth = sr300_depth(depth, frame.colour, self._rng, self._noise)
        return RGBD(frame.colour, depth)

    def auto_labels(self) -> tuple[LabelRecord, ...]:
        """synth's automatic labels (polygons in px) of the last frame :meth:`capture` delivered, from the exact
        render (before depth noise): what a simulated view is pre-labelled with."""
        from synth.annotate import label_records

        if self._last is None or self._renderer is None:
            raise RuntimeError("auto_labels: no frame captured yet")
        cam, frame = self._last
        return label_records(self._renderer, cam, frame.code, [p.instance for p in self.scene.placed], frame.depth_mm)

    def close(self) -> None:
        """Free the renderer's GL copies of the scene."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._last = None


def synth_scene(
    catalog: list[CatalogProduct], seed: int, objects: int, tote_mm: tuple[float, float, float]
) -> tuple[SimScene, tuple[ObjectRecord, ...]]:
    """A tote scene sampled and settled as synth samples its scenes (distinct products, brand up), seeded by
    ``seed`` alone so that a resumed session rebuilds the same scene; with the object records to store."""
    from PIL import Image

    from synth.render import Placed
    from synth.scene import ProductShape, sample_scene

    rng = np.random.default_rng([seed])
    shapes = [ProductShape(p.slug, p.shape, p.size_mm, p.brand_region) for p in catalog]
    spec = sample_scene(shapes, rng, objects, tote_mm)
    by_slug = {p.slug: p for p in catalog}
    placed = []
    for o in spec.objects:
        product = by_slug[o.slug]
        faces = {}
        for face, file in product.texture_files.items():
            with Image.open(file) as image:
                faces[face] = image.convert("RGB")
        placed.append(
            Placed(
                o.instance,
                product.shape,
                product.size_mm,
                faces,
                product.brand_region,
                product.barcode_region,
                o.T_world_obj,
            )
        )
    records = tuple(
        ObjectRecord(o.slug, o.instance, o.T_world_obj.tolist(), BrandFacing(o.brand_facing)) for o in spec.objects
    )
    return SimScene(tuple(placed), tote_mm, spec.light_rgb, spec.light_intensity), records
