"""The simulated cell: the arm's moves, faults and actual pose; the camera rendering from that pose."""

from __future__ import annotations

import numpy as np
import pytest

from capture.cell import Cell
from capture.hardware import Arm, ArmError, Camera, FrameDropped, ProtectiveStop
from capture.kinematics import forward_kinematics, pose_error
from capture.plan import ViewPlan
from capture.sim import SimArm, SimCamera, SimScene
from synth.camera import Camera as SynthCamera
from synth.depth_noise import SR300Noise
from synth.render import SceneRenderer
from tests.capture.conftest import top_of


def test_sim_backends_satisfy_the_protocols(one_product_scene: SimScene) -> None:
    cell = Cell()
    arm = SimArm(cell.home_joints)
    camera = SimCamera(one_product_scene, arm, cell)
    assert isinstance(arm, Arm) and isinstance(camera, Camera)
    assert camera.depth_scale_mm == 1.0 and camera.intrinsics.width == 640


def test_arm_reaches_planned_poses_and_refuses_unreachable_ones(default_plan: ViewPlan) -> None:
    arm = SimArm(default_plan.cell.home_joints)
    for v in default_plan.views[:5]:
        arm.move_pose(v.T_base_flange)
        dt, dr = pose_error(arm.actual_tcp_pose(), v.T_base_flange)
        assert dt < 1e-6 and dr < 1e-9
        assert v.joints is not None
        np.testing.assert_allclose(arm.actual_joints(), v.joints, atol=1e-9)  # the plan's nearest solution
    before = arm.actual_joints()
    far = np.eye(4)
    far[:3, 3] = (2000.0, 0.0, 0.0)
    with pytest.raises(ArmError, match="out of reach"):
        arm.move_pose(far)
    np.testing.assert_array_equal(arm.actual_joints(), before)
    with pytest.raises(ArmError, match="joint limits"):
        arm.move_joints(np.array([0.0, 0.0, 4.0, 0.0, 0.0, 0.0]))


def test_pose_noise_moves_the_actual_pose_by_about_its_sigma(default_plan: ViewPlan) -> None:
    arm = SimArm(default_plan.cell.home_joints, np.random.default_rng(5), pose_noise_mm=0.5, pose_noise_deg=0.1)
    errors = []
    for v in default_plan.views:
        arm.move_pose(v.T_base_flange)
        errors.append(pose_error(arm.actual_tcp_pose(), v.T_base_flange))
    dt = np.array([e[0] for e in errors])
    dr = np.degrees([e[1] for e in errors])
    # |3 normal(0, σ)| has mean ≈ 1.6 σ
    assert 0.4 < dt.mean() < 1.3 and 0.08 < dr.mean() < 0.26
    assert np.all(dt > 0)


def test_protective_stop_holds_until_unlocked(default_plan: ViewPlan) -> None:
    arm = SimArm(default_plan.cell.home_joints, protective_stop_on_moves=frozenset({1}))
    arm.move_pose(default_plan.views[0].T_base_flange)
    where = arm.actual_joints()
    with pytest.raises(ProtectiveStop):
        arm.move_pose(default_plan.views[1].T_base_flange)
    assert arm.protective_stopped
    np.testing.assert_array_equal(arm.actual_joints(), where)
    with pytest.raises(ProtectiveStop, match="unlock"):
        arm.move_pose(default_plan.views[1].T_base_flange)
    arm.unlock_protective_stop()
    assert not arm.protective_stopped
    arm.move_pose(default_plan.views[1].T_base_flange)
    assert default_plan.views[1].joints is not None
    np.testing.assert_allclose(arm.actual_joints(), default_plan.views[1].joints, atol=1e-9)


def test_camera_renders_from_the_pose_the_arm_actually_reached(
    one_product_scene: SimScene, default_plan: ViewPlan
) -> None:
    cell = default_plan.cell
    arm = SimArm(cell.home_joints, np.random.default_rng(2), pose_noise_mm=3.0, pose_noise_deg=1.0)
    camera = SimCamera(one_product_scene, arm, cell)
    zenith = next(v for v in default_plan.views if v.sphere_index == 0)
    arm.move_pose(zenith.T_base_flange)
    frame = camera.capture()
    camera.close()
    assert frame.colour.shape == (480, 640, 3) and frame.depth.shape == (480, 640)
    assert frame.colour.dtype == np.uint8 and frame.depth.dtype == np.uint16
    T_actual = np.linalg.inv(cell.T_base_tote) @ arm.actual_tcp_pose() @ cell.T_flange_cam
    T_planned = np.linalg.inv(cell.T_base_tote) @ zenith.T_base_cam
    np.testing.assert_allclose(camera.T_world_cam(), T_actual)
    s = one_product_scene
    i = camera.intrinsics
    renderer = SceneRenderer(list(s.placed), s.tote_mm, s.light_rgb, s.light_intensity)
    try:
        actual = renderer.render(SynthCamera(i.fx, i.fy, i.cx, i.cy, i.width, i.height, T_actual))
        planned = renderer.render(SynthCamera(i.fx, i.fy, i.cx, i.cy, i.width, i.height, T_planned))
    finally:
        renderer.close()
    np.testing.assert_array_equal(frame.depth, actual.depth_mm)
    assert np.mean(frame.depth != planned.depth_mm) > 0.05  # the noise moved the camera visibly
    # straight down from 350 mm above the aim point (40 mm over the floor), the product's top is at the centre
    expected = default_plan.radius_mm + cell.aim_height_mm - top_of(s)
    centre = frame.depth[230:250, 310:330].astype(float)
    assert abs(np.median(centre) - expected) < 12.0  # the noise: 3 mm and 1° at 350 mm


def test_depth_noise_and_dropped_frames_follow_the_seed(one_product_scene: SimScene, default_plan: ViewPlan) -> None:
    cell = default_plan.cell

    def run(seed: int) -> tuple[list[bool], list[np.ndarray]]:
        rng = np.random.default_rng(seed)
        arm = SimArm(cell.home_joints)
        camera = SimCamera(one_product_scene, arm, cell, rng, depth_noise=SR300Noise(), drop_rate=0.3)
        arm.move_pose(default_plan.views[0].T_base_flange)
        dropped, depths = [], []
        try:
            for _ in range(12):
                try:
                    depths.append(camera.capture().depth)
                    dropped.append(False)
                except FrameDropped:
                    dropped.append(True)
        finally:
            camera.close()
        return dropped, depths

    dropped, depths = run(7)
    assert 0 < sum(dropped) < len(dropped)
    again, depths_again = run(7)
    assert again == dropped
    for a, b in zip(depths, depths_again, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(depths[0], depths[1])  # fresh noise each frame
    exact = SimCamera(one_product_scene, SimArm(cell.home_joints), cell)
    exact.arm.move_pose(default_plan.views[0].T_base_flange)
    clean = exact.capture().depth
    exact.close()
    assert np.mean(depths[0] == 0) > np.mean(clean == 0)  # the SR300 model drops depth at edges and speckles
    with pytest.raises(ValueError, match="drop_rate"):
        SimCamera(one_product_scene, SimArm(cell.home_joints), cell, drop_rate=1.0)


def test_home_outside_the_limits_is_refused() -> None:
    with pytest.raises(ValueError, match="home_joints"):
        SimArm(np.array([0.0, 0.0, 4.0, 0.0, 0.0, 0.0]))
    assert forward_kinematics(Cell().home_joints)[2, 2] < -0.99  # home looks down
