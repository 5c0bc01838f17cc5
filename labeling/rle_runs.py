"""COCO run-length encodings read as runs, without decoding them into masks.

A COCO RLE lists alternating runs of 0s and 1s over the mask in column-major order (down each column, columns left
to right), starting with 0s; the compressed form (``counts`` a string) packs each count into 5-bit chunks offset by
48, with a continuation bit (0x20), a sign bit in the last chunk (0x10), and every count after the second stored as
the difference to the count two before it (pycocotools' ``rleFrString``). Reading the runs directly is what makes
fitting rectangles to thousands of masks cheap: a mask's hull needs only each run's first and last pixel.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from labeling.masks import RLE

Ints = NDArray[np.int64]


def rle_counts(rle: RLE) -> Ints:
    """The run lengths of ``rle`` (zeros first), from a compressed (str or bytes) or uncompressed (list) RLE."""
    counts = rle["counts"]
    if isinstance(counts, list):
        return np.asarray(counts, dtype=np.int64)
    raw = counts.encode("ascii") if isinstance(counts, str) else bytes(counts)
    chunks = np.frombuffer(raw, dtype=np.uint8).astype(np.int64) - 48
    if chunks.size == 0:
        return np.zeros(0, np.int64)
    last = (chunks & 0x20) == 0  # a chunk without the continuation bit ends its count
    group = np.concatenate([[0], np.cumsum(last)[:-1]])
    starts = np.flatnonzero(np.concatenate([[True], last[:-1]]))
    position = np.arange(chunks.size) - starts[group]
    values = np.zeros(int(group[-1]) + 1, np.int64)
    np.add.at(values, group, (chunks & 0x1F) << (5 * position))
    ends = np.flatnonzero(last)
    negative = (chunks[ends] & 0x10) != 0
    values[negative] -= np.int64(1) << (5 * (position[ends[negative]] + 1))
    # counts from the third on are differences to the count two before: a running sum along each parity
    out = values.copy()
    out[1::2] = np.cumsum(values[1::2])
    out[2::2] = np.cumsum(values[2::2])
    return out


def hull_points(rle: RLE) -> NDArray[np.float64]:
    """Corner points ``(N, 2)`` (x, y in pixels, origin top-left, pixel (i, j) the square [j, j+1] × [i, i+1])
    whose convex hull is the hull of the mask's pixel squares: each run's first and last pixel, and for a run
    that wraps into later columns, those columns' ends. Empty for an empty mask."""
    height = int(rle["size"][0])
    counts = rle_counts(rle)
    begin = np.concatenate([[0], np.cumsum(counts)[:-1]])
    ones = np.arange(1, counts.size, 2)
    ones = ones[counts[ones] > 0]
    if ones.size == 0 or height == 0:
        return np.zeros((0, 2), np.float64)
    first = begin[ones]
    last = first + counts[ones] - 1
    c0, r0 = np.divmod(first, height)
    c1, r1 = np.divmod(last, height)
    one_column = c0 == c1
    a0, a1, b0, b1 = c0[one_column], c1[one_column], r0[one_column], r1[one_column]
    inside = [(a0, b0), (a0 + 1, b0), (a1, b1 + 1), (a1 + 1, b1 + 1)]
    w0, w1, v0, v1 = c0[~one_column], c1[~one_column], r0[~one_column], r1[~one_column]
    top, bottom = np.zeros_like(w0), np.full_like(w0, height)
    wrapping = [
        (w0, v0), (w0 + 1, v0), (w0, bottom), (w0 + 1, bottom),  # the first column, from the run's start down
        (w1, top), (w1 + 1, top), (w1, v1 + 1), (w1 + 1, v1 + 1),  # the last column, from the top to its end
        (w0 + 1, top), (w1, bottom),  # the full columns between
    ]  # fmt: skip
    xs = np.concatenate([x for x, _ in inside + wrapping])
    ys = np.concatenate([y for _, y in inside + wrapping])
    return np.stack([xs, ys], axis=1).astype(np.float64)
