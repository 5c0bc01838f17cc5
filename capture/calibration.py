"""Hand-eye calibration of the wrist camera: ``T_flange_cam`` from views of a ChArUco board taken at several arm
poses, solved by ``cv2.calibrateHandEye`` with each of its methods; the result, with its date and residuals, kept
as a small JSON file that ``textpnp capture run --hand-eye FILE`` loads.

Frames and units: millimetres, degrees where a person reads them. ``base``: the arm's base frame (see
:mod:`capture.kinematics`); ``flange``: the tool flange, as the arm *reports* it; ``cam``: the colour camera's
optical frame (OpenCV: z along the optical axis, x right, y down the image); ``board``: see :mod:`capture.charuco`.
Each view gives ``T_base_flange`` (the arm) and ``T_cam_board`` (the board's pose in the image); with the right
``T_flange_cam`` every view puts the board at the same place, ``T_base_board = T_base_flange · T_flange_cam ·
T_cam_board``. How far the views disagree on that place is the residual by which the methods are compared.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from capture.cell import Cell
from capture.charuco import BoardPose, BoardSpec, detect_board
from capture.hardware import Arm, ArmError, Camera, FrameDropped
from capture.kinematics import nearest_solution
from capture.plan import clearance_problem, plan_views

log = logging.getLogger(__name__)

METHODS: dict[str, int] = {
    "TSAI": cv2.CALIB_HAND_EYE_TSAI,
    "PARK": cv2.CALIB_HAND_EYE_PARK,
    "HORAUD": cv2.CALIB_HAND_EYE_HORAUD,
    "ANDREFF": cv2.CALIB_HAND_EYE_ANDREFF,
    "DANIILIDIS": cv2.CALIB_HAND_EYE_DANIILIDIS,
}
MIN_VIEWS = 3  # two relative motions with non-parallel rotation axes: the least AX = XB can be solved from
FORMAT = "textpnp-hand-eye/1"
ROLL_DEG = 30.0


class CalibrationError(Exception):
    """The views cannot give a hand-eye transform (too few with the board found, every method failed)."""


class HandEyeFileError(ValueError):
    """A hand-eye file that cannot be read or holds no rigid ``T_flange_cam``."""


@dataclass(frozen=True)
class Observation:
    """One calibration view: its number, the flange pose the arm reported there (mm) and the board seen there;
    ``board`` None (and ``reason``) when the view gave none."""

    index: int
    T_base_flange: NDArray[np.float64] | None
    board: BoardPose | None
    reason: str | None = None


@dataclass(frozen=True)
class MethodResult:
    """One method's ``T_flange_cam`` (mm) and how far the views then disagree on where the board lies: RMS over
    views and board corners of each corner's distance from its mean position (``spread_mm``), RMS distance of the
    board's origin from its mean (``translation_mm``), RMS angle of its rotation from their mean
    (``rotation_deg``). ``error``: why the method gave no transform (the residuals are then infinite)."""

    method: str
    T_flange_cam: NDArray[np.float64] | None
    spread_mm: float
    translation_mm: float
    rotation_deg: float
    error: str | None = None


@dataclass(frozen=True)
class HandEyeCalibration:
    """The chosen method's ``T_flange_cam`` (mm), when it was solved (ISO 8601, UTC), every method's residuals, the
    views used and those skipped (index, reason), the board, and the board's mean pose ``T_base_board`` (mm)."""

    T_flange_cam: NDArray[np.float64]
    method: str
    date: str
    methods: tuple[MethodResult, ...]
    views_used: tuple[int, ...]
    skipped: tuple[tuple[int, str], ...]
    board: BoardSpec
    T_base_board: NDArray[np.float64]

    def result(self, method: str) -> MethodResult:
        return next(m for m in self.methods if m.method == method)


def calibration_poses(
    cell: Cell, count: int, radius_mm: float | None = None, roll_deg: float = ROLL_DEG
) -> list[NDArray[np.float64]]:
    """``count`` flange poses (mm) looking at the tote's centre: views of the capture plan (with the cell's nominal
    hand-eye transform) spread evenly along its tour, each turned about the optical axis by ``roll_deg``, to one
    side and the other in turn (where the arm reaches it clear of the tote and the table; else not turned). The
    capture views alone turn the camera about horizontal axes and the vertical: the roll adds the third axis,
    which keeps the rotation of ``T_flange_cam`` from resting on small differences of the others."""
    plan = plan_views(cell) if radius_mm is None else plan_views(cell, radius_mm)
    reachable = plan.reachable
    if count < MIN_VIEWS:
        raise ValueError(f"poses: at least {MIN_VIEWS} are needed, got {count}")
    if count > len(reachable):
        raise ValueError(f"poses: the plan reaches {len(reachable)} views, {count} asked")
    picks = np.round(np.linspace(0, len(reachable) - 1, count)).astype(int)
    T_cam_flange = np.linalg.inv(cell.T_flange_cam)
    poses, joints = [], cell.home_joints
    for k, i in enumerate(picks):
        view = reachable[int(i)]
        roll = math.radians(roll_deg if k % 2 else -roll_deg)
        R = np.eye(4)
        R[:2, :2] = [[math.cos(roll), -math.sin(roll)], [math.sin(roll), math.cos(roll)]]
        T = view.T_base_cam @ R @ T_cam_flange
        ik = nearest_solution(T, joints)
        if ik.joints is None or clearance_problem(ik.joints, cell) is not None:
            T, ik = view.T_base_flange, nearest_solution(view.T_base_flange, joints)
        poses.append(T)
        joints = ik.joints if ik.joints is not None else joints
    return poses


def collect_observations(
    arm: Arm,
    camera: Camera,
    poses: Sequence[NDArray[np.float64]],
    spec: BoardSpec,
    *,
    retries: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[Observation]:
    """Move to each pose, grab a frame (``retries`` more tries after a dropped frame or a failed move), find the
    board, and note the flange pose the arm reports then. ``progress(done, total)`` after each view."""
    out: list[Observation] = []
    intrinsics = camera.intrinsics
    for index, pose in enumerate(poses):
        reason = ""
        observation: Observation | None = None
        for _ in range(retries + 1):
            try:
                arm.move_pose(pose)
                frame = camera.capture()
            except (ArmError, FrameDropped) as exc:
                reason = f"{'move failed' if isinstance(exc, ArmError) else 'frame dropped'}: {exc}"
                continue
            board = detect_board(frame.colour, intrinsics, spec)
            if board is None:
                observation = Observation(index, arm.actual_tcp_pose(), None, "board not found")
            else:
                observation = Observation(index, arm.actual_tcp_pose(), board)
            break
        if observation is None:
            observation = Observation(index, None, None, reason)
        if observation.reason:
            log.warning("calibration view %d skipped: %s", index, observation.reason)
        out.append(observation)
        if progress:
            progress(index + 1, len(poses))
    return out


def _mean_rotation(Rs: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
    """The chordal L2 mean of rotations: the rotation nearest their sum."""
    U, _, Vt = np.linalg.svd(np.sum(Rs, axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return np.asarray(U @ D @ Vt, np.float64)


def _angle_deg(R: NDArray[np.float64]) -> float:
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return math.degrees(math.atan2(0.5 * float(np.linalg.norm(w)), (float(np.trace(R)) - 1.0) / 2.0))


def board_poses(used: Sequence[Observation], T_flange_cam: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """``T_base_board`` (mm) of each view through ``T_flange_cam``."""
    out = []
    for o in used:
        assert o.T_base_flange is not None and o.board is not None
        out.append(o.T_base_flange @ T_flange_cam @ o.board.T_cam_board)
    return out


def residuals(
    used: Sequence[Observation], T_flange_cam: NDArray[np.float64], spec: BoardSpec
) -> tuple[float, float, float, NDArray[np.float64]]:
    """(spread_mm, translation_mm, rotation_deg, mean ``T_base_board``) of the views through ``T_flange_cam``
    (see :class:`MethodResult`)."""
    poses = board_poses(used, T_flange_cam)
    corners = spec.corners_mm()
    points = np.stack([corners @ T[:3, :3].T + T[:3, 3] for T in poses])  # (views, corners, 3)
    spread = float(np.sqrt(np.mean(np.sum((points - points.mean(axis=0)) ** 2, axis=2))))
    origins = np.stack([T[:3, 3] for T in poses])
    translation = float(np.sqrt(np.mean(np.sum((origins - origins.mean(axis=0)) ** 2, axis=1))))
    R_mean = _mean_rotation([T[:3, :3] for T in poses])
    rotation = float(np.sqrt(np.mean([_angle_deg(R_mean.T @ T[:3, :3]) ** 2 for T in poses])))
    mean = np.eye(4)
    mean[:3, :3], mean[:3, 3] = R_mean, origins.mean(axis=0)
    return spread, translation, rotation, mean


def _solve(used: Sequence[Observation], method: str) -> NDArray[np.float64]:
    R_g2b = [o.T_base_flange[:3, :3] for o in used if o.T_base_flange is not None]
    t_g2b = [o.T_base_flange[:3, 3].reshape(3, 1) for o in used if o.T_base_flange is not None]
    R_t2c = [o.board.T_cam_board[:3, :3] for o in used if o.board is not None]
    t_t2c = [o.board.T_cam_board[:3, 3].reshape(3, 1) for o in used if o.board is not None]
    R, t = cv2.calibrateHandEye(R_g2b, t_g2b, R_t2c, t_t2c, method=METHODS[method])
    R, t = np.asarray(R, np.float64), np.asarray(t, np.float64).reshape(3)
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        raise CalibrationError("no finite solution")
    U, _, Vt = np.linalg.svd(R)  # the nearest rotation: some methods return one a little off orthonormal
    T = np.eye(4)
    T[:3, :3] = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))]) @ Vt
    T[:3, 3] = t
    return T


def solve_hand_eye(observations: Sequence[Observation], spec: BoardSpec) -> HandEyeCalibration:
    """Solve ``T_flange_cam`` with every method of :data:`METHODS` and keep the one whose views agree best on
    where the board lies (smallest ``spread_mm``). Views without a board are skipped and reported; fewer than
    :data:`MIN_VIEWS` with one raise :class:`CalibrationError`."""
    used = [o for o in observations if o.board is not None and o.T_base_flange is not None]
    skipped = tuple((o.index, o.reason or "no board") for o in observations if o.board is None)
    if len(used) < MIN_VIEWS:
        detail = "; ".join(f"view {i}: {r}" for i, r in skipped) or "no views given"
        raise CalibrationError(f"{len(used)} view(s) with the board found, at least {MIN_VIEWS} needed ({detail})")
    results = []
    for method in METHODS:
        try:
            X = _solve(used, method)
        except (cv2.error, CalibrationError) as exc:
            log.warning("hand-eye method %s failed: %s", method, exc)
            results.append(MethodResult(method, None, math.inf, math.inf, math.inf, str(exc).strip()))
            continue
        spread, translation, rotation, _ = residuals(used, X, spec)
        results.append(MethodResult(method, X, spread, translation, rotation))
    best = min(results, key=lambda r: r.spread_mm)
    if best.T_flange_cam is None:
        raise CalibrationError("every hand-eye method failed: " + "; ".join(f"{r.method}: {r.error}" for r in results))
    _, _, _, T_base_board = residuals(used, best.T_flange_cam, spec)
    return HandEyeCalibration(
        best.T_flange_cam,
        best.method,
        datetime.now(UTC).isoformat(timespec="seconds"),
        tuple(results),
        tuple(o.index for o in used),
        skipped,
        spec,
        T_base_board,
    )


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def save_hand_eye(calibration: HandEyeCalibration, path: Path) -> None:
    """Write the calibration as JSON to ``path``, atomically (a temporary file beside it, then a rename)."""
    data: dict[str, Any] = {
        "format": FORMAT,
        "units": "mm",
        "T_flange_cam": calibration.T_flange_cam.tolist(),
        "method": calibration.method,
        "date": calibration.date,
        "residuals": {
            r.method: {
                "spread_mm": _finite(r.spread_mm),
                "translation_mm": _finite(r.translation_mm),
                "rotation_deg": _finite(r.rotation_deg),
                **({"error": r.error} if r.error else {}),
            }
            for r in calibration.methods
        },
        "views_used": list(calibration.views_used),
        "skipped": [{"view": i, "reason": reason} for i, reason in calibration.skipped],
        "board": {**asdict(calibration.board), "squares": list(calibration.board.squares)},
        "T_base_board": calibration.T_base_board.tolist(),
    }
    tmp = path.with_name(path.name + ".part")
    try:
        with tmp.open("w", encoding="utf-8") as f:
            json.dump(data, f, indent=2)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # no half-written file left beside ``path``
        raise


def checked_transform(value: Any, name: str = "T_flange_cam") -> NDArray[np.float64]:
    """A rigid 4×4 transform (mm) from JSON, or :class:`HandEyeFileError` naming what is wrong."""
    try:
        T = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        raise HandEyeFileError(f"{name}: expected a 4 × 4 matrix of numbers") from None
    if T.shape != (4, 4):
        raise HandEyeFileError(f"{name}: expected a 4 × 4 matrix of finite numbers, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise HandEyeFileError(f"{name}: expected a 4 × 4 matrix of finite numbers, it holds NaN or infinity")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise HandEyeFileError(f"{name}: its upper-left 3 × 3 is no rotation")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise HandEyeFileError(f"{name}: its last row must be 0, 0, 0, 1")
    if np.linalg.norm(T[:3, 3]) > 1000.0:
        raise HandEyeFileError(f"{name}: the camera {np.linalg.norm(T[:3, 3]):.0f} mm from the flange (mm expected)")
    return T


def load_hand_eye(path: Path) -> NDArray[np.float64]:
    """``T_flange_cam`` (mm) from a file :func:`save_hand_eye` wrote."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise HandEyeFileError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise HandEyeFileError(f"{path}: cannot be read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise HandEyeFileError(f"{path}: malformed JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise HandEyeFileError(f"{path}: not a hand-eye file (format {FORMAT!r} expected)")
    if data.get("units") != "mm":
        raise HandEyeFileError(f"{path}: units must be 'mm', got {data.get('units')!r}")
    try:
        return checked_transform(data.get("T_flange_cam"))
    except HandEyeFileError as exc:
        raise HandEyeFileError(f"{path}: {exc}") from None
