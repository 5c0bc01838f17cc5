"""The paper's augmentation: two levels of motion blur and two of out-of-focus blur per base view."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

LEVELS = (
    ("motion_blur_1", "motion", 7),
    ("motion_blur_2", "motion", 15),
    ("defocus_1", "defocus", 3),
    ("defocus_2", "defocus", 6),
)


def motion_kernel(length_px: int, angle_deg: float) -> NDArray[np.float32]:
    kernel = np.zeros((length_px, length_px), dtype=np.float32)
    kernel[length_px // 2, :] = 1.0
    rotation = cv2.getRotationMatrix2D((length_px / 2 - 0.5, length_px / 2 - 0.5), angle_deg, 1.0)
    rotated = np.asarray(cv2.warpAffine(kernel, rotation, (length_px, length_px)), dtype=np.float32)
    return np.asarray(rotated / rotated.sum(), dtype=np.float32)


def disk_kernel(radius_px: int) -> NDArray[np.float32]:
    size = 2 * radius_px + 1
    yy, xx = np.mgrid[:size, :size] - radius_px
    kernel = (xx**2 + yy**2 <= radius_px**2).astype(np.float32)
    return np.asarray(kernel / kernel.sum(), dtype=np.float32)


def augmentations(colour: NDArray[np.uint8], rng: np.random.Generator) -> list[tuple[str, NDArray[np.uint8]]]:
    """The four blurred copies of a view (labels unchanged), each named for the view's ``augmentation``."""
    out = []
    for name, kind, size in LEVELS:
        kernel = motion_kernel(size, float(rng.uniform(0, 180))) if kind == "motion" else disk_kernel(size)
        blurred = cv2.filter2D(colour, -1, kernel, borderType=cv2.BORDER_REFLECT)
        out.append((name, np.asarray(blurred, dtype=np.uint8)))
    return out
