"""Capture sessions: the actual pose as ``T_world_cam``, retries, missing views, protective stops, resume."""

from __future__ import annotations

import io

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from capture.cell import Cell
from capture.hardware import RGBD, ArmError, FrameDropped, Intrinsics
from capture.plan import ViewPlan, plan_views
from capture.session import CapturedView, SessionStopped, run_session
from capture.sim import SimArm, SimCamera, SimScene


class StubCamera:
    """A camera that drops the frames numbered in ``drops`` (0-based over all grabs) and otherwise returns a small
    frame whose depth holds the grab number, noting the arm's actual pose at each grab."""

    def __init__(self, arm: SimArm, drops: set[int] = set()) -> None:  # noqa: B006 (never mutated)
        self.arm, self.drops, self.grabs = arm, drops, 0
        self.poses: list[NDArray[np.float64]] = []

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics(40.0, 40.0, 16.0, 12.0, 32, 24)

    @property
    def depth_scale_mm(self) -> float:
        return 1.0

    def capture(self) -> RGBD:
        number = self.grabs
        self.grabs += 1
        if number in self.drops:
            raise FrameDropped(f"stub drop {number}")
        self.poses.append(self.arm.actual_tcp_pose())
        return RGBD(np.zeros((24, 32, 3), np.uint8), np.full((24, 32), number, np.uint16))


class FlakyArm(SimArm):
    """A simulated arm whose moves numbered in ``fail`` (0-based) fail with an ArmError."""

    def __init__(self, cell: Cell, fail: set[int]) -> None:
        super().__init__(cell.home_joints)
        self.fail, self.tried = fail, 0

    def move_pose(self, T_base_flange: NDArray[np.float64]) -> None:
        number = self.tried
        self.tried += 1
        if number in self.fail:
            raise ArmError(f"stub fault {number}")
        super().move_pose(T_base_flange)


def _depth_value(view: CapturedView) -> int:
    assert view.depth_png is not None
    with Image.open(io.BytesIO(view.depth_png)) as image:
        return int(np.asarray(image)[0, 0])


def test_T_world_cam_is_the_actual_noisy_pose_not_the_commanded_one(default_plan: ViewPlan) -> None:  # noqa: N802
    cell = default_plan.cell
    arm = SimArm(cell.home_joints, np.random.default_rng(3), pose_noise_mm=1.0, pose_noise_deg=0.3)
    camera = StubCamera(arm)
    views = list(run_session(default_plan, arm, camera))
    assert [v.index for v in views] == list(range(31)) and not any(v.missing for v in views)
    T_tote_base = np.linalg.inv(cell.T_base_tote)
    for view, actual, planned in zip(views, camera.poses, default_plan.views, strict=True):
        assert view.T_world_cam is not None
        T = np.array(view.T_world_cam)
        np.testing.assert_allclose(T, T_tote_base @ actual @ cell.T_flange_cam, atol=1e-9)
        commanded = T_tote_base @ planned.T_base_cam
        assert np.linalg.norm(T[:3, 3] - commanded[:3, 3]) > 0.05  # the noise moved it: not the commanded pose
        assert view.intrinsics == {"fx": 40.0, "fy": 40.0, "cx": 16.0, "cy": 12.0, "width": 32.0, "height": 24.0}
        assert view.colour_png is not None and view.colour_png.startswith(b"\x89PNG")


def test_dropped_frames_are_retried_then_the_view_is_recorded_missing(default_plan: ViewPlan) -> None:
    arm = SimArm(default_plan.cell.home_joints)
    # view 0: grabs 0, 1 dropped, 2 delivered; view 1: grabs 3, 4, 5 dropped (all three tries); view 2: grab 6
    camera = StubCamera(arm, drops={0, 1, 3, 4, 5})
    views = list(run_session(default_plan, arm, camera, retries=2))
    assert len(views) == 31
    assert not views[0].missing and views[0].attempts == 3 and _depth_value(views[0]) == 2
    assert views[1].missing and views[1].colour_png is None and views[1].depth_png is None
    assert views[1].reason is not None and "frame dropped" in views[1].reason and "3 attempts" in views[1].reason
    assert views[1].T_world_cam is None and views[1].intrinsics["width"] == 32
    assert not views[2].missing and _depth_value(views[2]) == 6
    assert sum(v.missing for v in views) == 1


def test_no_retries_means_one_try(default_plan: ViewPlan) -> None:
    arm = SimArm(default_plan.cell.home_joints)
    views = list(run_session(default_plan, arm, StubCamera(arm, drops={0}), retries=0))
    assert views[0].missing and views[0].attempts == 1 and not views[1].missing
    with pytest.raises(ValueError, match="retries"):
        list(run_session(default_plan, arm, StubCamera(arm), retries=-1))


def test_failed_moves_are_retried_then_recorded_missing(default_plan: ViewPlan) -> None:
    arm = FlakyArm(default_plan.cell, fail={0, 2, 3, 4})
    views = list(run_session(default_plan, arm, StubCamera(arm), retries=1))
    assert not views[0].missing and views[0].attempts == 2  # move 0 failed, move 1 made it
    assert views[1].missing and views[1].reason is not None and "move failed: stub fault 3" in views[1].reason
    assert not views[2].missing and views[2].attempts == 2  # move 4 failed, move 5 made it


def test_unreachable_views_are_recorded_missing_with_the_plans_reason() -> None:
    plan = plan_views(Cell(tote_mm=(550.0, 0.0, -100.0)))
    lost = [v for v in plan.views if not v.reachable]
    assert lost
    arm = SimArm(plan.cell.home_joints)
    camera = StubCamera(arm)
    views = list(run_session(plan, arm, camera))
    assert len(views) == 31
    for v in lost:
        record = views[v.index]
        assert record.missing and record.reason == f"unreachable: {v.reason}"
    assert camera.grabs == 31 - len(lost)  # no grab where the arm cannot go


def test_protective_stop_asks_then_resumes(default_plan: ViewPlan) -> None:
    arm = SimArm(default_plan.cell.home_joints, protective_stop_on_moves=frozenset({4}))
    asked: list[str] = []

    def confirm(reason: str) -> bool:
        asked.append(reason)
        return True

    views = list(run_session(default_plan, arm, StubCamera(arm), confirm=confirm))
    assert len(asked) == 1 and "protective stop at view 4" in asked[0]
    assert len(views) == 31 and not any(v.missing for v in views)
    assert views[4].attempts == 1  # the stop is no failed try of the view
    assert not arm.protective_stopped


def test_protective_stop_refused_stops_the_session_and_skip_resumes_it(default_plan: ViewPlan) -> None:
    arm = SimArm(default_plan.cell.home_joints, protective_stop_on_moves=frozenset({6}))
    taken: list[CapturedView] = []
    with pytest.raises(SessionStopped) as stopped:
        for view in run_session(default_plan, arm, StubCamera(arm), confirm=lambda reason: False):
            taken.append(view)
    assert stopped.value.index == 6 and [v.index for v in taken] == list(range(6))
    assert arm.protective_stopped
    arm.unlock_protective_stop()
    camera = StubCamera(arm)
    rest = list(run_session(default_plan, arm, camera, skip={v.index for v in taken}))
    assert [v.index for v in rest] == list(range(6, 31)) and camera.grabs == 25
    with pytest.raises(SessionStopped):  # no one to ask: a stop ends the session
        arm2 = SimArm(default_plan.cell.home_joints, protective_stop_on_moves=frozenset({0}))
        list(run_session(default_plan, arm2, StubCamera(arm2)))


def test_simulated_views_carry_synths_labels(one_product_scene: SimScene, default_plan: ViewPlan) -> None:
    cell = default_plan.cell
    arm = SimArm(cell.home_joints)
    camera = SimCamera(one_product_scene, arm, cell)
    try:
        views = list(run_session(default_plan, arm, camera, labeller=camera.auto_labels, skip=set(range(2, 31))))
    finally:
        camera.close()
    assert [v.index for v in views] == [0, 1]
    for view in views:
        kinds = {label.kind.value for label in view.labels}
        assert "object" in kinds and all(label.instance == 1 for label in view.labels)
