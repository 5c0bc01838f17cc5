"""Rigid transforms as 4 × 4 row-major nested lists; ``T_a_b`` maps points in frame b to frame a."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

ORTHONORMAL_TOLERANCE = 1e-4


class TransformError(ValueError):
    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def validate_transform(raw: Any, field: str) -> list[list[float]]:
    """Check a rigid transform: 4 × 4 finite numbers, orthonormal rotation with det +1, last row 0 0 0 1."""
    if not isinstance(raw, list | tuple) or len(raw) != 4:
        raise TransformError(field, "must be a 4 × 4 matrix (a list of 4 rows)")
    rows: list[list[float]] = []
    for r, row in enumerate(raw):
        if not isinstance(row, list | tuple) or len(row) != 4:
            raise TransformError(f"{field}[{r}]", "must be a row of 4 numbers")
        values: list[float] = []
        for c, value in enumerate(row):
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise TransformError(f"{field}[{r}][{c}]", f"must be a finite number, got {value!r}")
            values.append(float(value))
        rows.append(values)
    matrix = np.array(rows)
    if not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0], atol=ORTHONORMAL_TOLERANCE):
        raise TransformError(f"{field}[3]", "last row must be [0, 0, 0, 1]")
    rotation = matrix[:3, :3]
    error = float(np.abs(rotation.T @ rotation - np.eye(3)).max())
    if error > ORTHONORMAL_TOLERANCE:
        raise TransformError(field, f"rotation part is not orthonormal (max |RᵀR − I| = {error:.3g})")
    if np.linalg.det(rotation) < 0:
        raise TransformError(field, "rotation part is a reflection (determinant −1)")
    return rows
