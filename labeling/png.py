"""Fast lossless PNG encoding of image arrays (rendered frames, depth maps).

Pillow's encoder picks a filter per row by trying all five, which made encoding a 640 × 480 frame cost more
than rendering it. Rendered images are smooth along rows, so one fixed filter (Sub: each byte minus the same
channel's byte one pixel to the left) taken for the whole image with numpy, and zlib at its fastest level, give
files about as small in a third of the time. Any PNG decoder reads the result.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
from numpy.typing import NDArray

SIGNATURE = b"\x89PNG\r\n\x1a\n"
FILTER_SUB = 1
COLOUR_TYPES = {1: 0, 2: 4, 3: 2, 4: 6}  # channels → PNG colour type (grey, grey + alpha, RGB, RGBA)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_png(image: NDArray[np.generic], level: int = 1) -> bytes:
    """A PNG of ``image``: (h, w) or (h, w, c) with c in 1–4 channels, uint8 or uint16 (16-bit samples, e.g.
    depth in mm). ``level`` is zlib's compression level (1 fastest, 9 smallest)."""
    if image.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"image dtype must be uint8 or uint16, got {image.dtype}")
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in COLOUR_TYPES):
        raise ValueError(f"image shape must be (h, w) or (h, w, 1..4), got {image.shape}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"image has no pixels: shape {image.shape}")
    height, width = image.shape[:2]
    channels = 1 if image.ndim == 2 else image.shape[2]
    bit_depth = 16 if image.dtype == np.uint16 else 8
    pixel_bytes = channels * bit_depth // 8
    rows = np.ascontiguousarray(image, dtype=">u2" if bit_depth == 16 else np.uint8).view(np.uint8)
    rows = rows.reshape(height, width * pixel_bytes)
    filtered = np.empty((height, width * pixel_bytes + 1), dtype=np.uint8)
    filtered[:, 0] = FILTER_SUB
    filtered[:, 1 : 1 + pixel_bytes] = rows[:, :pixel_bytes]
    np.subtract(rows[:, pixel_bytes:], rows[:, :-pixel_bytes], out=filtered[:, 1 + pixel_bytes :])  # mod 256
    header = struct.pack(">IIBBBBB", width, height, bit_depth, COLOUR_TYPES[channels], 0, 0, 0)
    return (
        SIGNATURE
        + _chunk(b"IHDR", header)
        + _chunk(b"IDAT", zlib.compress(filtered.tobytes(), level))
        + _chunk(b"IEND", b"")
    )
