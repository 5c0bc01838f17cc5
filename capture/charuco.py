"""The ChArUco calibration board: its layout, a printable (or renderable) image of it, and its pose in a colour
image (OpenCV's ``cv2.aruco``: ``CharucoBoard``, ``CharucoDetector``, then ``solvePnP`` on the interpolated
chessboard corners).

Frames: the **board** frame is OpenCV's: origin at the board's top-left outer corner as printed, x to the right
along the first row, y down the columns, z into the board (away from a viewer in front of it). Units: millimetres;
image points in px (origin top-left); poses ``T_a_b`` are 4×4 matrices (frame b expressed in frame a).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from capture.hardware import Intrinsics

log = logging.getLogger(__name__)

# at least this many chessboard corners for a pose: fewer leave PnP on a handful of points along one edge
MIN_CORNERS = 8
DICTIONARIES = {"DICT_4X4_50": cv2.aruco.DICT_4X4_50, "DICT_5X5_100": cv2.aruco.DICT_5X5_100}


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: ``squares`` (columns, rows) of ``square_mm``, ArUco markers of ``marker_mm`` from
    ``dictionary`` in the white squares. The default, 7 × 5 squares of 30 mm (210 × 150 mm), fills about half
    of the SR300's view from the capture stand-off of 350 mm and prints on A4."""

    squares: tuple[int, int] = (7, 5)
    square_mm: float = 30.0
    marker_mm: float = 22.0
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if min(self.squares) < 3:
            raise ValueError(f"squares: at least 3 × 3, got {self.squares}")
        if not 0 < self.marker_mm < self.square_mm:
            raise ValueError(f"marker_mm: must lie in (0, square_mm = {self.square_mm:g}), got {self.marker_mm:g}")
        if self.dictionary not in DICTIONARIES:
            raise ValueError(f"dictionary: one of {sorted(DICTIONARIES)}, got {self.dictionary!r}")

    @property
    def size_mm(self) -> tuple[float, float]:
        """(width, height) of the squares' area (mm)."""
        return self.squares[0] * self.square_mm, self.squares[1] * self.square_mm

    def board(self) -> Any:
        """The ``cv2.aruco.CharucoBoard``."""
        dictionary = cv2.aruco.getPredefinedDictionary(DICTIONARIES[self.dictionary])
        return cv2.aruco.CharucoBoard(self.squares, self.square_mm, self.marker_mm, dictionary)

    def corners_mm(self) -> NDArray[np.float64]:
        """Every chessboard corner (N, 3) in the board frame (mm), in the detector's id order."""
        return np.asarray(self.board().getChessboardCorners(), np.float64).reshape(-1, 3)

    def image(self, px_per_mm: float, margin_mm: float = 10.0) -> NDArray[np.uint8]:
        """The board as a grey image with a white margin of ``margin_mm`` all round, ``px_per_mm`` px per mm:
        the squares' area starts ``margin_mm`` in from the top-left corner, exactly to scale."""
        width, height = self.size_mm
        size = (round((width + 2 * margin_mm) * px_per_mm), round((height + 2 * margin_mm) * px_per_mm))
        margin = round(margin_mm * px_per_mm)
        if (
            abs(size[0] - 2 * margin - width * px_per_mm) > 1e-6
            or abs(size[1] - 2 * margin - height * px_per_mm) > 1e-6
        ):
            raise ValueError(f"px_per_mm: {px_per_mm:g} gives no whole number of pixels per square and margin")
        return np.asarray(self.board().generateImage(size, marginSize=margin, borderBits=1), np.uint8)


@dataclass(frozen=True)
class BoardPose:
    """A board seen in one image: ``T_cam_board`` (mm; camera frame: OpenCV's, z along the optical axis), the
    number of chessboard corners it rests on and their RMS reprojection error (px)."""

    T_cam_board: NDArray[np.float64]
    corners: int
    reprojection_px: float


def camera_matrix(intrinsics: Intrinsics) -> NDArray[np.float64]:
    return np.array([[intrinsics.fx, 0.0, intrinsics.cx], [0.0, intrinsics.fy, intrinsics.cy], [0.0, 0.0, 1.0]])


def detect_board(colour: NDArray[np.uint8], intrinsics: Intrinsics, spec: BoardSpec) -> BoardPose | None:
    """The board's pose in an RGB image (H, W, 3) taken with ``intrinsics`` (undistorted pinhole), or None when
    fewer than :data:`MIN_CORNERS` of its chessboard corners are found."""
    if colour.ndim != 3 or colour.shape[2] != 3:
        raise ValueError(f"colour: expected an (H, W, 3) RGB image, got shape {colour.shape}")
    grey = cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY)
    detector = cv2.aruco.CharucoDetector(spec.board())
    corners, ids, _, _ = detector.detectBoard(grey)
    if ids is None or corners is None or len(ids) < MIN_CORNERS:
        log.debug("board: %d corners found, %d needed", 0 if ids is None else len(ids), MIN_CORNERS)
        return None
    image_points = np.asarray(corners, np.float64).reshape(-1, 2)
    object_points = spec.corners_mm()[np.asarray(ids, np.intp).ravel()]
    K, dist = camera_matrix(intrinsics), np.zeros(5)
    ok, rvec, tvec = cv2.solvePnP(object_points, image_points, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(object_points, image_points, K, dist, rvec, tvec)
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, K, dist)
    error = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - image_points) ** 2, axis=1))))
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = np.asarray(tvec, np.float64).ravel()
    return BoardPose(T, len(ids), error)
