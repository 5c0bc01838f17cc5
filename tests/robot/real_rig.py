"""A real cell for the tests, faked only at the hardware's protocol boundaries: the arms are ur-rtde's receive and
control interfaces answered as a controller answers them (in process), the gripper is the Robotiq URCap socket of
``fake_urcap`` and the cup the RTDE IO of ``fake_rtde`` (their own processes), the fixed camera renders the objects
the operator laid out (:class:`RenderedTote`), and the operator types at a scripted prompt
(:class:`ScriptedOperator`)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from capture.hardware import RGBD, Camera, Intrinsics
from capture.kinematics import (
    UR3,
    UR5,
    URModel,
    forward_kinematics,
    nearest_solution,
    pose_from_vector,
    vector_from_pose,
)
from capture.ur_rtde import URRTDEArm
from labeling.records import LabelRecord
from robot.cell_scene import CellObject, load_scene
from robot.cell_spec import default_cell
from robot.operator import LayOut, PromptOperator
from robot.real_cell import CellCameras, CellSuction, RealCell
from robot.robotiq import URCAP_PORT, RobotiqGripper, gripper_model
from robot.sim_camera import CellCamera, looking_down
from robot.sim_cell import SimCell
from robot.sim_layout import SimCellLayout
from robot.vacuum import RTDEVacuum
from tests.fake_peers import peers

VALVE = 5  # the cup's valve on standard digital output 5, its sensor on analog input 0


class Controller:
    """A UR controller as ur-rtde's receive and control interfaces answer it: a moveJ or moveL ends where it was
    sent (a line's end solved nearest the joints, as the controller's own kinematics would), every command noted;
    no contact is ever felt."""

    def __init__(self, model: URModel, joints: NDArray[np.float64]) -> None:
        self.model = model
        self.q = np.asarray(joints, np.float64).copy()
        self.calls: list[tuple[str, list[float]]] = []
        self._progress = -1
        self.lose_connection_at: int | None = None  # the controller's n-th moveL fails as a lost connection does

    # the receive interface
    def getActualQ(self) -> list[float]:  # noqa: N802 (ur-rtde's names)
        return [float(v) for v in self.q]

    def getActualTCPPose(self) -> list[float]:  # noqa: N802
        return vector_from_pose(forward_kinematics(self.q, model=self.model))

    def isProtectiveStopped(self) -> bool:  # noqa: N802
        return False

    def isConnected(self) -> bool:  # noqa: N802
        return True

    # the control interface
    def setTcp(self, tcp_offset: list[float]) -> bool:  # noqa: N802
        return True

    def moveJ(self, q: list[float], speed: float, acceleration: float) -> bool:  # noqa: N802
        self.calls.append(("moveJ", list(q)))
        self.q = np.asarray(q, np.float64)
        return True

    def moveL(self, pose: list[float], speed: float, acceleration: float, asynchronous: bool = False) -> bool:  # noqa: N802
        self.calls.append(("moveL", list(pose)))
        if self.lose_connection_at is not None and sum(k == "moveL" for k, _ in self.calls) >= self.lose_connection_at:
            raise RuntimeError("RTDE control: the connection to the controller was lost")
        result = nearest_solution(pose_from_vector(pose), self.q, model=self.model)
        assert result.joints is not None, "the controller was sent a line it cannot reach"
        self.q = result.joints
        if asynchronous:
            self._progress = -3 - self._progress  # a finished asynchronous move: -1 and -2 in turn
        return True

    def getAsyncOperationProgress(self) -> int:  # noqa: N802
        return self._progress

    def startContactDetection(self, direction: list[float]) -> bool:  # noqa: N802
        return True

    def readContactDetection(self) -> bool:  # noqa: N802
        return False

    def stopContactDetection(self) -> bool:  # noqa: N802
        return True

    def stopJ(self, a: float) -> None:  # noqa: N802
        self.calls.append(("stopJ", [a]))

    def stopL(self, a: float) -> None:  # noqa: N802
        self.calls.append(("stopL", [a]))

    def disconnect(self) -> None:
        pass


def _arm(controller: Controller) -> URRTDEArm:
    return URRTDEArm(
        "10.0.0.1",
        receive_factory=lambda h: controller,
        control_factory=lambda h: controller,
        dashboard_factory=None,
        model=controller.model,
    )


class RenderedTote:
    """The cell's fixed camera (a :class:`capture.hardware.Camera`) seeing what was laid out in the cluttered tote:
    the simulation's renderer of those objects at rest, which do not move when the arms do."""

    def __init__(self, layout: SimCellLayout) -> None:
        self.sim = SimCell(layout)
        self.camera: CellCamera | None = None

    def show(self, objects: Sequence[CellObject]) -> None:
        self.close()
        self.camera = load_scene(self.sim, objects, np.random.default_rng(0))

    def _shown(self) -> CellCamera:
        assert self.camera is not None, "nothing laid out yet"
        return self.camera

    @property
    def intrinsics(self) -> Intrinsics:
        return self._shown().intrinsics

    @property
    def depth_scale_mm(self) -> float:
        return 1.0

    def capture(self) -> RGBD:
        return self._shown().capture()

    def ground_truth(self) -> tuple[LabelRecord, ...]:
        return self._shown().ground_truth()

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()
            self.camera = None


class EmptyTote:
    """A camera looking straight down from ``T_world_cam`` on an empty tote floor ``height_mm`` below it: grey, flat
    depth, nothing labelled (the fakes do not move objects, so nothing set down there ever shows)."""

    def __init__(self, T_world_cam: NDArray[np.float64], intrinsics: Intrinsics, height_mm: float) -> None:
        self.T_world_cam, self.intrinsics, self.height_mm = T_world_cam, intrinsics, height_mm
        self.depth_scale_mm = 1.0

    def capture(self) -> RGBD:
        h, w = self.intrinsics.height, self.intrinsics.width
        return RGBD(np.full((h, w, 3), 128, np.uint8), np.full((h, w), round(self.height_mm), np.uint16))

    def ground_truth(self) -> tuple[LabelRecord, ...]:
        return ()


class ScriptedOperator(PromptOperator):
    """The operator at a prompt typing ``answers`` in order, every line shown and question asked noted; laying out a
    scene puts ``scenes[name]`` in front of the camera."""

    def __init__(self, tote: RenderedTote, answers: Sequence[str], scenes: dict[str, list[CellObject]]) -> None:
        self.said: list[str] = []
        self.asked: list[str] = []
        self._answers = iter(answers)
        self._tote, self._scenes = tote, scenes
        super().__init__(self._ask, self.said.append)

    def _ask(self, question: str) -> str:
        self.asked.append(question)
        try:
            return next(self._answers)
        except StopIteration:
            raise EOFError(question) from None

    def lay_out(self, job: LayOut) -> None:
        super().lay_out(job)
        wanted = {i for i, _ in job.objects}
        self._tote.show([o for o in self._scenes[job.scene] if o.instance in wanted])


@dataclass
class Rig:
    cell: RealCell
    cameras: CellCameras
    tote: RenderedTote
    ur5: Controller
    ur3: Controller


@contextmanager
def real_rig(nodeid: str, object_at: float | None, uncluttered_camera: bool = False) -> Iterator[Rig]:
    """The paper's cell over fake peers: ``object_at`` where an object stops the closing fingers (counts; None:
    nothing between them); ``uncluttered_camera``: a second camera, 700 mm above the uncluttered tote."""
    layout = SimCellLayout.from_cell(default_cell())
    with peers(nodeid, URCAP_PORT) as launch:
        options = ["--activation-s", "0.05"] + ([] if object_at is None else ["--object-at", str(object_at)])
        gripper = RobotiqGripper(
            launch("tests.robot.fake_urcap", URCAP_PORT, *options), model=gripper_model("2f-140"), settle_s=0.05
        )
        cup = RTDEVacuum(
            launch("tests.capture.fake_rtde", 30004, "--analog-input0", "1.0", "--vacuum-analog", f"{VALVE},0,4.6"),
            output=VALVE,
            analog_input=0,
        )
        ur5 = Controller(UR5, np.asarray(layout.ur5_home_joints, np.float64))
        ur3 = Controller(UR3, np.asarray(layout.ur3_home_joints, np.float64))
        tote = RenderedTote(layout)
        try:
            cell = RealCell(layout, _arm(ur5), _arm(ur3), gripper, CellSuction(cup))
            fixed = default_cell().camera
            views: list[tuple[Camera, NDArray[np.float64]]] = [(tote, fixed.T_world_cam)]
            if uncluttered_camera:
                centre = layout.uncluttered_tote.T_world_tote[:3, 3]
                T = looking_down((float(centre[0]), float(centre[1]), float(centre[2])), 700.0)
                views.append((EmptyTote(T, fixed.intrinsics, 700.0), T))
            yield Rig(cell, CellCameras(views), tote, ur5, ur3)
        finally:
            tote.close()
            cup.close()
            gripper.disconnect()
