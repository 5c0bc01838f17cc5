"""UR5 kinematics: the numpy DH chain against known poses and ur-analytic-ik, and the FK → IK round trip."""

from __future__ import annotations

import math

import numpy as np
import pytest
import ur_analytic_ik  # type: ignore[import-untyped]

from capture.kinematics import (
    JOINT_LIMITS_RAD,
    forward_kinematics,
    ik_solutions,
    nearest_solution,
    nearest_turns,
    pose_error,
    within_limits,
)


def test_zero_pose_is_the_dh_table_stretched_out() -> None:
    T = forward_kinematics(np.zeros(6))
    # at zero the arm lies along -x: x = a2 + a3, y = -(d4 + d6), z = d1 - d5 (mm), tool z along -y
    np.testing.assert_allclose(T[:3, 3], [-817.25, -191.45, -5.491], atol=1e-9)
    np.testing.assert_allclose(T[:3, 2], [0.0, -1.0, 0.0], atol=1e-12)


def test_forward_kinematics_matches_ur_analytic_ik_in_mm() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 6)
        ours = forward_kinematics(q)
        theirs = np.asarray(ur_analytic_ik.ur5.forward_kinematics(*q))
        np.testing.assert_allclose(ours[:3, :3], theirs[:3, :3], atol=1e-12)
        np.testing.assert_allclose(ours[:3, 3], 1000.0 * theirs[:3, 3], atol=1e-9)


def test_round_trip_of_200_random_joint_vectors_within_limits() -> None:
    rng = np.random.default_rng(17)
    worst_mm = worst_rad = 0.0
    for _ in range(200):
        q = rng.uniform(JOINT_LIMITS_RAD[:, 0], JOINT_LIMITS_RAD[:, 1])
        T = forward_kinematics(q)
        result = nearest_solution(T, q)
        assert result.joints is not None, result.reason
        assert within_limits(result.joints)
        dt, dr = pose_error(forward_kinematics(result.joints), T)
        worst_mm, worst_rad = max(worst_mm, dt), max(worst_rad, dr)
        # the nearest solution to where the arm is, is where the arm is (turns included)
        np.testing.assert_allclose(result.joints, q, atol=1e-6)
    assert worst_mm <= 1e-6  # 1e-9 m
    assert worst_rad <= 1e-9


def test_every_solution_reaches_the_pose() -> None:
    q = np.radians([30.0, -80.0, 70.0, -60.0, -90.0, 10.0])
    T = forward_kinematics(q)
    solutions = ik_solutions(T)
    assert len(solutions) == 8
    for s in solutions:
        dt, dr = pose_error(forward_kinematics(s), T)
        assert dt < 1e-6 and dr < 1e-9


def test_out_of_reach_pose_has_no_solution_and_says_why() -> None:
    T = np.eye(4)
    T[:3, 3] = (1500.0, 0.0, 300.0)  # the UR5 reaches 850 mm
    result = nearest_solution(T, np.zeros(6))
    assert result.joints is None and result.reason is not None and "out of reach" in result.reason


def test_nearest_turns_respects_the_limits() -> None:
    # base: -170° is nearest to 200° one turn up; 10° would be nearest to 350° at 370°, beyond the ±360° limit;
    # the elbow may not pass ±180°: of -175° the turn nearest to 170° is -175° itself, not 185°
    s = np.radians([-170.0, 10.0, -175.0, 0.0, 0.0, 0.0])
    current = np.radians([200.0, 350.0, 170.0, 0.0, 0.0, -359.0])
    q = nearest_turns(s, current)
    assert q is not None
    np.testing.assert_allclose(np.degrees(q), [190.0, 10.0, -175.0, 0.0, 0.0, -360.0], atol=1e-9)


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="joints"):
        forward_kinematics(np.zeros(5))
    with pytest.raises(ValueError, match="T_base_flange"):
        ik_solutions(np.eye(3))


def test_rotation_vectors_round_trip_including_near_half_a_turn() -> None:
    from capture.kinematics import axis_angle_from_rotation, rotation_from_axis_angle

    rng = np.random.default_rng(8)
    axes = rng.normal(size=(50, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 44), [0.0, 1e-9, np.pi - 1e-7, np.pi - 1e-3, 1e-4, 2.0]])
    for axis, angle in zip(axes, angles, strict=True):
        v = axis * angle
        R = rotation_from_axis_angle(v)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        back = axis_angle_from_rotation(R)
        np.testing.assert_allclose(rotation_from_axis_angle(back), R, atol=1e-9)
        if angle < np.pi - 1e-3:  # at half a turn the axis's sign is a free choice
            np.testing.assert_allclose(back, v, atol=1e-9)


def test_ur_pose_vectors_are_metres_and_rotation_vectors() -> None:
    from capture.kinematics import pose_from_vector, vector_from_pose

    T = pose_from_vector([0.4, -0.1, 0.25, 0.0, np.pi, 0.0])  # tool pointing down, as the controller reports it
    np.testing.assert_allclose(T[:3, 3], [400.0, -100.0, 250.0])
    np.testing.assert_allclose(T[:3, :3], np.diag([-1.0, 1.0, -1.0]), atol=1e-12)
    q = np.array([0.3, -1.2, 1.1, -1.4, -1.5, 0.4])
    F = forward_kinematics(q)
    np.testing.assert_allclose(pose_from_vector(vector_from_pose(F)), F, atol=1e-9)
    with pytest.raises(ValueError, match="6 finite numbers"):
        pose_from_vector([0.0, 0.0, 0.0])
