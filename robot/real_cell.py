"""The real placement cell as the placement chains see it (:class:`robot.chain_cell.ChainCell`): the two arms behind
the planner's checks (:class:`robot.real_arm.CheckedArm`), the Robotiq gripper, the vacuum cup on the UR3's IO, the
cell's cameras, wall-clock time; and the evidence a real trial is judged by, the tools' own signals.

The brand-name paper's outcomes on a real cell: "“First Pick Succ.,” if the suction cup stably suck the item without
dropping it" and "Pick Succ.: The picking stage is success if the robot can grasp the object without dropping it
before placing it" — here the suction's filtered "well attached" and the gripper's "object detected", sampled after
every motion and wait from the stage's lift to its release (:class:`SignalEvidence`); the place is confirmed by the
operator (:mod:`robot.real_placement`).

Units: millimetres, seconds (wall clock since the cell was opened); ``T_world_*`` in the cell's world frame.
"""

from __future__ import annotations

import io
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from capture.hardware import RGBD, Camera, FrameDropped, Intrinsics
from capture.kinematics import UR3, UR5, URModel
from robot.cell_boxes import static_boxes
from robot.chain_cell import ChainGripper, HasSlug
from robot.hardware import GripperError, PathArm, Suction, ToolError
from robot.link_clearance import LinkClearance
from robot.place_check import HoldMonitor, StageWatches
from robot.real_arm import CellFault, CheckedArm
from robot.robotiq import GripperLinkError
from robot.sim_model import SimCellLayout
from robot.suction_signal import SuctionSignal, SuctionThresholds

log = logging.getLogger(__name__)

R = TypeVar("R")
TOOLS = ("gripper", "suction")
SAME_VIEW_MM = 1.0  # a camera pose this close to a camera's own is that camera's view


class ReadableSuction(Suction, Protocol):
    """A :class:`robot.hardware.Suction` whose filtered signal can be read (:class:`robot.vacuum.RTDEVacuum`)."""

    signal: SuctionSignal

    @property
    def vacuum_is_on(self) -> bool: ...


class CellSuction:
    """The cup as the chains use it (:class:`robot.chain_cell.ChainSuction`): ``cup`` with per-product thresholds
    (``thresholds`` by slug, the calibrated ones; others keep the cup's own)."""

    def __init__(self, cup: ReadableSuction, thresholds: Mapping[str, SuctionThresholds] | None = None) -> None:
        self.cup = cup
        self._thresholds = dict(thresholds or {})
        self._default = cup.signal.thresholds

    def expect(self, slug: str | None) -> None:
        self.cup.signal.thresholds = self._thresholds.get(slug or "", self._default)

    def vacuum_on(self) -> None:
        self._valve(self.cup.vacuum_on)

    def vacuum_off(self) -> None:
        self._valve(self.cup.vacuum_off)

    def _valve(self, switch: Callable[[], None]) -> None:
        """A valve write the controller did not take is the cell's fault (the IO connection), not the trial's."""
        try:
            switch()
        except ToolError as e:
            raise CellFault(f"vacuum: {e}") from e

    @property
    def vacuum(self) -> bool:
        return bool(self.cup.vacuum_is_on)

    @property
    def live(self) -> bool:
        """The vacuum is on past its grace window: its "well attached" is evidence."""
        return self.cup.signal.live

    @property
    def something_on_tip(self) -> bool:
        return bool(self.cup.something_on_tip)

    @property
    def well_attached(self) -> bool:
        return bool(self.cup.well_attached)


class CellGripper:
    """The gripper as the chains use it (:class:`robot.chain_cell.ChainGripper`): the chains activate it before every
    grasp, which the simulation's takes at once but the Robotiq's reset-and-activate takes seconds, fingers moving;
    so it is activated once, and again only after it refused a command (a fault the activation clears)."""

    def __init__(self, gripper: ChainGripper) -> None:
        self.inner = gripper
        self._active = False

    def activate(self) -> None:
        if not self._active:
            self.inner.activate()
            self._active = True

    def _checked(self, command: Callable[[], R]) -> R:
        try:
            return command()
        except GripperLinkError as e:  # the URCap's socket, not a refusal: the cell's fault
            raise CellFault(f"gripper: {e}") from e
        except GripperError:
            self._active = False
            raise

    def open(self, speed: float = 1.0, force: float = 0.5) -> None:
        self._checked(lambda: self.inner.open(speed, force))

    def close(self, speed: float = 1.0, force: float = 0.5) -> bool:
        return self._checked(lambda: self.inner.close(speed, force))

    def move_to_mm(self, opening_mm: float, speed: float = 1.0, force: float = 0.5) -> object:
        return self._checked(lambda: self.inner.move_to_mm(opening_mm, speed, force))

    @property
    def object_detected(self) -> bool:
        return bool(self._checked(lambda: self.inner.object_detected))

    @property
    def opening_mm(self) -> float:
        return float(self._checked(lambda: self.inner.opening_mm))


@dataclass(frozen=True)
class Laid:
    """An object of the scene as the operator laid it out: its product and its ``T_world_obj`` (mm)."""

    slug: str
    T_world_obj: NDArray[np.float64]


class RealCell:
    """The real cell of ``layout`` (from the cell file): ``ur5`` / ``ur3`` the controllers' arms (checked moves),
    ``gripper`` on the UR5, ``suction`` on the UR3, ``products`` the scene as the operator laid it out. ``sleep`` and
    ``clock``: wall time (a test passes its own)."""

    def __init__(
        self,
        layout: SimCellLayout,
        ur5: PathArm,
        ur3: PathArm,
        gripper: ChainGripper,
        suction: CellSuction,
        *,
        table_clearance_mm: float = 20.0,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.layout = layout
        floor = layout.table_top_z_mm + table_clearance_mm
        boxes = static_boxes(layout)
        self._sleep, self._clock = sleep, clock
        self._t0 = clock()
        self._after: list[Callable[[], None]] = []

        def checked(real: PathArm, model: URModel, T_world_base: NDArray[np.float64]) -> CheckedArm:
            clearance = LinkClearance(model, T_world_base, boxes)
            return CheckedArm(
                real, model, T_world_base, min_link_z_mm=floor, clearance=clearance, after_move=self._moved
            )

        self.ur5 = checked(ur5, UR5, layout.T_world_ur5_base)
        self.ur3 = checked(ur3, UR3, layout.T_world_ur3_base)
        self.gripper = CellGripper(gripper)
        self.suction = suction
        self.laid: dict[int, Laid] = {}

    # --- the scene, as laid out ---------------------------------------------------------------------------------
    def lay_out(self, objects: Mapping[int, Laid]) -> None:
        """The scene the operator laid out in the cluttered tote (instance → product and pose)."""
        self.laid = dict(objects)

    @property
    def products(self) -> Mapping[int, HasSlug]:
        return self.laid

    def object_poses(self) -> dict[int, NDArray[np.float64]]:
        """Where the operator laid each object (a real cell does not track them: the trial finds its object by
        perception, and the operator judges where it ended)."""
        return {i: o.T_world_obj.copy() for i, o in self.laid.items()}

    def held_by(self, tool: str) -> frozenset[int]:
        if tool not in TOOLS:
            raise ValueError(f"tool: one of {TOOLS}, got {tool!r}")
        return frozenset()  # no contacts to read: the tools' signals say whether they hold something

    # --- time -------------------------------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self._clock() - self._t0

    def wait(self, seconds: float) -> None:
        self._sleep(max(0.0, seconds))
        self._moved()

    def after_moves(self, callback: Callable[[], None] | None) -> None:
        """Call ``callback`` after every motion and wait (None: stop); the evidence samples the signals there."""
        self._after = [] if callback is None else [callback]

    def _moved(self) -> None:
        for callback in self._after:
            callback()

    def stop(self) -> None:
        """Stop both arms where they are (an interrupted trial: nothing moves on)."""
        for arm in (self.ur5, self.ur3):
            try:
                arm.stop()
            except Exception as e:  # stopping one arm must not keep the other moving
                log.error("%s: stop: %s", arm.model.name, e)

    # --- the tools' poses ---------------------------------------------------------------------------------------
    def _arm_tool(self, tool: str) -> tuple[CheckedArm, NDArray[np.float64]]:
        if tool == "gripper":
            return self.ur5, self.layout.T_flange_gripper
        if tool == "suction":
            return self.ur3, self.layout.T_flange_cup
        raise ValueError(f"tool: one of {TOOLS}, got {tool!r}")

    def T_world_tcp(self, tool: str) -> NDArray[np.float64]:  # noqa: N802 (frames in names)
        arm, T_flange_tcp = self._arm_tool(tool)
        return np.asarray(arm.T_world_base @ arm.actual_tcp_pose() @ T_flange_tcp)

    def flange_for(self, tool: str, T_world_tcp: NDArray[np.float64]) -> NDArray[np.float64]:
        arm, T_flange_tcp = self._arm_tool(tool)
        return np.asarray(np.linalg.inv(arm.T_world_base) @ T_world_tcp @ np.linalg.inv(T_flange_tcp))


class CellCameras:
    """The real cell's cameras as one :class:`robot.chain_cell.ChainCamera`: ``views`` are (camera, its
    ``T_world_cam``) pairs, the first the fixed camera over the cluttered tote. A chain points it at a view by
    setting :attr:`T_world_cam` to that camera's pose; a pose no camera has is refused at the next capture."""

    def __init__(self, views: Sequence[tuple[Camera, NDArray[np.float64]]]) -> None:
        if not views:
            raise ValueError("views: at least the fixed camera")
        self.views = [(camera, np.asarray(T, np.float64)) for camera, T in views]
        self.T_world_cam = self.views[0][1].copy()

    @property
    def current(self) -> Camera:
        """The camera the next capture takes (the one at :attr:`T_world_cam`); :class:`ToolError` if none is."""
        return self._current()

    def _current(self) -> Camera:
        for camera, T in self.views:
            near = float(np.linalg.norm(T[:3, 3] - self.T_world_cam[:3, 3])) < SAME_VIEW_MM
            if near and np.allclose(T[:3, :3], self.T_world_cam[:3, :3], atol=1e-3):
                return camera
        at = np.round(self.T_world_cam[:3, 3]).tolist()
        raise ToolError(f"no camera of this cell looks from {at} mm (cameras at: {self._poses()})")

    def _poses(self) -> str:
        return "; ".join(str(np.round(T[:3, 3]).tolist()) for _, T in self.views)

    @property
    def intrinsics(self) -> Intrinsics:
        return self._current().intrinsics

    def capture(self) -> RGBD:
        """A frame of the current camera; one dropped frame is taken again, a second is the camera's fault
        (:class:`capture.hardware.FrameDropped`: the run stops)."""
        camera = self._current()
        try:
            return camera.capture()
        except FrameDropped as e:
            log.warning("camera: %s; once more", e)
            return camera.capture()

    def close(self) -> None:
        for camera, _ in self.views:
            close = getattr(camera, "close", None)
            if callable(close):
                close()


class SignalEvidence(StageWatches):
    """The evidence of a real trial on object ``instance``: per pick stage a :class:`robot.place_check.HoldMonitor`
    fed the stage tool's signal (the gripper's "object detected" for ``pick``, the suction's "well attached" for
    ``first_pick``) after every motion and wait of ``cell`` from the stage's lift to its release; the signals as
    traces; key frames from ``cameras`` (PNG) where ``keyframes`` is on."""

    def __init__(self, cell: RealCell, cameras: CellCameras, instance: int, keyframes: bool = True) -> None:
        self.cell = cell
        self.cameras = cameras
        self.instance = instance
        self.want_keyframes = keyframes
        self.keyframes: dict[str, bytes] = {}
        super().__init__()
        cell.after_moves(self.sample)

    def start(self, stage: str) -> None:
        self.monitors[stage] = HoldMonitor()
        self.monitors[stage].start(self.cell.time_s)
        self.sample()

    def stop(self, stage: str) -> None:
        if self.watching(stage):
            self.monitors[stage].stop(self.cell.time_s)

    def sample(self) -> None:
        """Read both tools' signals now: into the traces, and into a stage being watched."""
        t = self.cell.time_s
        try:
            g, s = self.cell.gripper, self.cell.suction
            detected, attached = bool(g.object_detected), bool(s.well_attached)
            live = s.live  # within the grace window after the valve opens the cup's signal says nothing yet
            self.traces["gripper"].append([round(t, 3), round(float(g.opening_mm), 2), float(detected)])
            self.traces["suction"].append([round(t, 3), float(s.vacuum), float(attached)])
        except ToolError as e:  # a signal that cannot be read is no hold: the stage being watched says lost
            log.warning("evidence: %s", e)
            detected = attached = False
            live = True
        for stage, held in (("pick", detected), ("first_pick", attached)):
            if self.watching(stage) and (stage == "pick" or live):
                self.monitors[stage].sample(t, held)

    def keyframe(self, moment: str) -> None:
        """The fixed camera's colour image at ``moment`` (the first time it comes), as PNG."""
        if not self.want_keyframes or moment in self.keyframes:
            return
        from PIL import Image

        try:
            rgbd = self.cameras.views[0][0].capture()
        except Exception as e:  # a picture is never worth a trial: any camera error is logged
            log.warning("key frame %s: %s", moment, e)
            return
        buffer = io.BytesIO()
        Image.fromarray(rgbd.colour).save(buffer, format="PNG", optimize=True)
        self.keyframes[moment] = buffer.getvalue()
