"""The fast PNG encoder: what Pillow decodes from it is the array, bit for bit."""

from __future__ import annotations

import io

import numpy as np
import pytest
from numpy.typing import NDArray
from PIL import Image

from labeling.png import encode_png
from server.images import decode_colour, decode_depth


def decoded(data: bytes) -> NDArray[np.generic]:
    return np.asarray(Image.open(io.BytesIO(data)))


@pytest.mark.parametrize(
    ("shape", "dtype"),
    [
        ((48, 64, 3), np.uint8),
        ((48, 64, 4), np.uint8),
        ((48, 64), np.uint8),
        ((37, 61, 3), np.uint8),
        ((48, 64), np.uint16),
    ],
)
def test_round_trip_is_exact(shape: tuple[int, ...], dtype: type) -> None:
    rng = np.random.default_rng(1)
    image: NDArray[np.generic] = rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True).astype(dtype)
    assert np.array_equal(decoded(encode_png(image)), image)


def test_depth_passes_the_upload_checks_and_keeps_millimetres() -> None:
    depth = np.full((480, 640), 400, dtype=np.uint16)
    depth[100:200, 100:300] = 1234
    colour = np.zeros((480, 640, 3), dtype=np.uint8)
    assert decode_colour(encode_png(colour)).format == "png"
    assert decode_depth(encode_png(depth), 640, 480).mode.startswith("I;16")
    assert decoded(encode_png(depth))[150, 150] == 1234


def test_a_rendered_frame_compresses() -> None:
    y, x = np.mgrid[:480, :640]
    frame = np.dstack([x % 256, y % 256, (x // 4) % 256]).astype(np.uint8)
    assert len(encode_png(frame)) < frame.nbytes / 10


@pytest.mark.parametrize(
    ("image", "problem"),
    [
        (np.zeros((4, 4), dtype=np.float32), "dtype"),
        (np.zeros((4, 4, 5), dtype=np.uint8), "shape"),
        (np.zeros((4,), dtype=np.uint8), "shape"),
        (np.zeros((0, 4), dtype=np.uint8), "no pixels"),
    ],
)
def test_unsupported_arrays_are_refused_with_the_reason(image: NDArray[np.generic], problem: str) -> None:
    with pytest.raises(ValueError, match=problem):
        encode_png(image)
