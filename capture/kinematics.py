"""UR5 and UR3 (CB3) kinematics: numpy forward kinematics from the DH table, analytic inverse through
``ur-analytic-ik``.

Units: lengths in **millimetres** (as everywhere in the project), angles in radians; poses are 4×4 homogeneous
matrices named ``T_a_b`` (frame b expressed in frame a). ``base`` is the DH base frame of Universal Robots' table,
which is the frame the controller reports TCP poses in (ROS calls it ``base``; ROS's ``base_link`` is turned 180°
about z); ``flange`` is the DH frame 6, the tool flange (z out of the flange face), i.e. the TCP with a zero TCP
offset. ``ur-analytic-ik`` uses the same standard-DH chain and the same nominal UR5 / UR3 values in metres, so the
only conversion at its boundary is mm ↔ m.

Each arm is a :class:`URModel` (:data:`UR5`, :data:`UR3`); every function takes ``model=UR5`` as a keyword, so the
capture code that only knows the UR5 calls them as before.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import ur_analytic_ik  # type: ignore[import-untyped]
from numpy.typing import NDArray

Joints = NDArray[np.float64]  # (6,) radians: base, shoulder, elbow, wrist 1, wrist 2, wrist 3

# Universal Robots' nominal DH parameters of the UR5 (CB3), standard (distal) convention, mm and rad.
UR5_D_MM = (89.159, 0.0, 0.0, 109.15, 94.65, 82.3)
UR5_A_MM = (0.0, -425.0, -392.25, 0.0, 0.0, 0.0)
UR5_ALPHA_RAD = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

# Joint limits (rad). The CB3 allows ±360° on every joint; the elbow is kept within ±180° as in Universal Robots'
# ROS description, because beyond that the forearm runs into the upper arm.
JOINT_LIMITS_RAD: NDArray[np.float64] = np.array(
    [[-2 * math.pi, 2 * math.pi]] * 2 + [[-math.pi, math.pi]] + [[-2 * math.pi, 2 * math.pi]] * 3
)

# Universal Robots' nominal DH parameters of the UR3 (CB3), same convention and alphas as the UR5.
UR3_D_MM = (151.9, 0.0, 0.0, 112.35, 85.35, 81.9)
UR3_A_MM = (0.0, -243.65, -213.25, 0.0, 0.0, 0.0)
UR3_ALPHA_RAD = UR5_ALPHA_RAD


@dataclass(frozen=True)
class URModel:
    """One arm's kinematic model: its standard-DH table (mm, rad), joint limits (rad, (6, 2) low/high) and the
    ``ur-analytic-ik`` solver of the same table (metres in, a list of up to 8 joint vectors out)."""

    name: str
    d_mm: tuple[float, ...]
    a_mm: tuple[float, ...]
    alpha_rad: tuple[float, ...]
    limits: tuple[tuple[float, float], ...]
    ik: Callable[[NDArray[np.float64]], Sequence[NDArray[np.float64]]] = field(compare=False, repr=False)
    limits_rad: NDArray[np.float64] = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        for label in ("d_mm", "a_mm", "alpha_rad", "limits"):
            if len(getattr(self, label)) != 6:
                raise ValueError(f"{label}: expected 6 values (one per joint), got {len(getattr(self, label))}")
        limits = np.array(self.limits, np.float64)
        if limits.shape != (6, 2) or not np.all(limits[:, 0] < limits[:, 1]):
            raise ValueError(f"limits: expected 6 (low, high) pairs with low < high (rad), got {self.limits}")
        limits.flags.writeable = False
        object.__setattr__(self, "limits_rad", limits)

    @property
    def reach_mm(self) -> float:
        """The distance (mm) from the shoulder axis to the wrist centre fully stretched: |a2| + |a3|."""
        return abs(self.a_mm[1]) + abs(self.a_mm[2])


_LIMITS = tuple((float(low), float(high)) for low, high in JOINT_LIMITS_RAD)
UR5 = URModel("ur5", UR5_D_MM, UR5_A_MM, UR5_ALPHA_RAD, _LIMITS, ur_analytic_ik.ur5.inverse_kinematics)
UR3 = URModel("ur3", UR3_D_MM, UR3_A_MM, UR3_ALPHA_RAD, _LIMITS, ur_analytic_ik.ur3.inverse_kinematics)
MODELS: dict[str, URModel] = {m.name: m for m in (UR5, UR3)}


def _dh(theta: float, d: float, a: float, alpha: float) -> NDArray[np.float64]:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0.0, sa, ca, d], [0, 0, 0, 1]])


def joint_frames(q: Joints, *, model: URModel = UR5) -> list[NDArray[np.float64]]:
    """``T_base_i`` for i = 1..6 (mm): the DH frame after each joint; the last is ``T_base_flange``."""
    if np.shape(q) != (6,):
        raise ValueError(f"joints: expected 6 angles (rad), got shape {np.shape(q)}")
    T = np.eye(4)
    frames = []
    for theta, d, a, alpha in zip(q, model.d_mm, model.a_mm, model.alpha_rad, strict=True):
        T = T @ _dh(float(theta), d, a, alpha)
        frames.append(T)
    return frames


def forward_kinematics(q: Joints, *, model: URModel = UR5) -> NDArray[np.float64]:
    """``T_base_flange`` (mm) at joint angles ``q`` (rad)."""
    return joint_frames(q, model=model)[-1]


def within_limits(q: Joints, *, model: URModel = UR5) -> bool:
    """Whether every joint angle (rad) lies within the model's limits (:data:`JOINT_LIMITS_RAD` for both arms)."""
    limits = model.limits_rad
    return bool(np.all(q >= limits[:, 0]) and np.all(q <= limits[:, 1]))


def _to_metres(T_mm: NDArray[np.float64]) -> NDArray[np.float64]:
    T = np.array(T_mm, dtype=np.float64, order="C")
    T[:3, 3] /= 1000.0
    return T


def ik_solutions(T_base_flange: NDArray[np.float64], *, model: URModel = UR5) -> NDArray[np.float64]:
    """Every joint vector (rad, each angle in [-π, π]) that puts the flange at ``T_base_flange`` (mm): up to 8 rows
    of 6, none when the pose is out of reach. Joint limits are not applied (see :func:`nearest_solution`)."""
    if np.shape(T_base_flange) != (4, 4):
        raise ValueError(f"T_base_flange: expected a 4×4 matrix, got shape {np.shape(T_base_flange)}")
    solutions = model.ik(_to_metres(T_base_flange))
    return np.array([np.asarray(s, np.float64).reshape(6) for s in solutions]).reshape(-1, 6)


@dataclass(frozen=True)
class IKResult:
    """The chosen joint vector (rad) or None, and why not when None."""

    joints: Joints | None
    reason: str | None = None


def nearest_turns(solution: Joints, current: Joints, *, model: URModel = UR5) -> Joints | None:
    """``solution`` with each angle moved by whole turns (±2π) to the value within the joint limits nearest to
    ``current`` (rad); None when some angle fits the limits at no turn. Whole turns move no link."""
    out = np.empty(6)
    for i in range(6):
        low, high = model.limits_rad[i]
        k = round((float(current[i]) - float(solution[i])) / (2 * math.pi))
        fitting = [c for c in (float(solution[i]) + 2 * math.pi * (k + d) for d in (-1, 0, 1)) if low <= c <= high]
        if not fitting:
            return None
        out[i] = min(fitting, key=lambda c: abs(c - float(current[i])))
    return out


def joint_distance(a: Joints, b: Joints) -> float:
    """The largest single joint change (rad) between ``a`` and ``b``: what sets the duration of a joint move."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


def nearest_of(solutions: Iterable[Joints], current: Joints, *, model: URModel = UR5) -> Joints | None:
    """Of ``solutions``, each at its nearest turns, the one within limits whose largest joint change from
    ``current`` is smallest (ties: the smallest summed change); None when none fits the limits."""
    best: Joints | None = None
    best_key = (math.inf, math.inf)
    for s in solutions:
        q = nearest_turns(s, current, model=model)
        if q is None:
            continue
        key = (joint_distance(q, current), float(np.sum(np.abs(q - current))))
        if key < best_key:
            best, best_key = q, key
    return best


def nearest_solution(T_base_flange: NDArray[np.float64], current: Joints, *, model: URModel = UR5) -> IKResult:
    """The inverse-kinematics solution within the joint limits nearest to ``current`` (rad), see :func:`nearest_of`."""
    solutions = ik_solutions(T_base_flange, model=model)
    if len(solutions) == 0:
        return IKResult(None, "out of reach: no inverse kinematics solution for the flange pose")
    best = nearest_of(solutions, current, model=model)
    if best is None:
        return IKResult(None, f"joint limits: all {len(solutions)} inverse kinematics solutions break them")
    return IKResult(best)


def pose_error(T_a: NDArray[np.float64], T_b: NDArray[np.float64]) -> tuple[float, float]:
    """(translation error in mm, rotation error in rad) between two poses."""
    dt = float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]))
    R = T_a[:3, :3].T @ T_b[:3, :3]
    # atan2 of sine and cosine: acos of the trace alone loses half the digits near zero
    sine = 0.5 * float(np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]))
    return dt, math.atan2(sine, (float(np.trace(R)) - 1.0) / 2.0)


def rotation_from_axis_angle(axis_angle: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 3×3 rotation of a rotation vector (axis × angle in rad; Rodrigues), as UR controllers report poses."""
    v = np.asarray(axis_angle, np.float64).reshape(3)
    angle = float(np.linalg.norm(v))
    if angle < 1e-15:
        return np.eye(3)
    k = v / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.asarray(np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K, np.float64)


def axis_angle_from_rotation(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation vector (axis × angle, angle in [0, π] rad) of a 3×3 rotation; inverse of
    :func:`rotation_from_axis_angle`."""
    R = np.asarray(R, np.float64)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    sine, cosine = 0.5 * float(np.linalg.norm(w)), (float(np.trace(R)) - 1.0) / 2.0
    angle = math.atan2(sine, cosine)
    if angle < 1e-12:
        first: NDArray[np.float64] = 0.5 * w  # first order: the axis times a vanishing angle
        return first
    if math.pi - angle > 1e-3:
        return np.asarray(w / (2.0 * sine) * angle, np.float64)
    # near π the skew part vanishes: the symmetric part is (1 - cos θ) k kᵀ, its largest column gives the axis,
    # the skew part (2 sin θ k) its sign
    B = (R + R.T) / 2.0 - cosine * np.eye(3)
    axis = B[:, int(np.argmax(np.diag(B)))]
    axis = axis / np.linalg.norm(axis)
    if float(axis @ w) < 0:
        axis = -axis
    return np.asarray(axis * angle, np.float64)


def pose_from_vector(pose: Iterable[float]) -> NDArray[np.float64]:
    """``[x, y, z, rx, ry, rz]`` as the UR controller reports a TCP pose (metres, rotation vector in rad) → a 4×4
    pose in millimetres."""
    v = np.asarray(list(pose), np.float64)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise ValueError(f"pose: expected 6 finite numbers [x, y, z, rx, ry, rz], got {v.tolist()}")
    T = np.eye(4)
    T[:3, :3] = rotation_from_axis_angle(v[3:])
    T[:3, 3] = v[:3] * 1000.0
    return T


def vector_from_pose(T: NDArray[np.float64]) -> list[float]:
    """A 4×4 pose in millimetres → ``[x, y, z, rx, ry, rz]`` in metres and a rotation vector (rad), as the UR
    controller takes one (moveL)."""
    return [*(np.asarray(T[:3, 3], np.float64) / 1000.0).tolist(), *axis_angle_from_rotation(T[:3, :3]).tolist()]
