"""COCO run-length encodings read as runs, without decoding them into masks.

A COCO RLE lists alternating runs of 0s and 1s over the mask in column-major order (down each column, columns left
to right), starting with 0s; the compressed form (``counts`` a string) packs each count into 5-bit chunks offset by
48, with a continuation bit (0x20), a sign bit in the last chunk (0x10), and every count after the second stored as
the difference to the count two before it (pycocotools' ``rleFrString``). Reading the runs directly is what makes
fitting rectangles to thousands of masks cheap: a mask's hull needs only each run's first and last pixel.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from labeling.masks import RLE

Ints = NDArray[np.int64]


def rle_counts(rle: RLE) -> Ints:
    """The run lengths of ``rle`` (zeros first), from a compressed (str or bytes) or uncompressed (list) RLE."""
    counts = rle["counts"]
    if isinstance(counts, list):
        return np.asarray(counts, dtype=np.int64)
    chunks = np.frombuffer(_raw(counts), dtype=np.uint8).astype(np.int64) - 48
    if chunks.size == 0:
        return np.zeros(0, np.int64)
    values, _ = _chunk_values(chunks, (chunks & 0x20) == 0)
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


def runs_many(rles: Sequence[RLE]) -> tuple[Ints, Ints]:
    """The run lengths of every mask at once: ``(counts, owner)``, flat, each mask's runs in its own order (zeros
    first) and ``owner`` the index of the mask each run belongs to. Decoding thousands of compressed RLEs one by one
    is numpy's per-call overhead on tiny arrays; here it is a few passes over one buffer."""
    packed = [i for i, r in enumerate(rles) if not isinstance(r["counts"], list)]
    pieces: list[tuple[Ints, Ints]] = []
    if packed:
        raws = [_raw(rles[i]["counts"]) for i in packed]
        lengths = np.fromiter((len(r) for r in raws), np.int64, len(raws))
        chunks = np.frombuffer(b"".join(raws), dtype=np.uint8).astype(np.int64) - 48
        if chunks.size:
            chunk_owner = np.repeat(np.asarray(packed, np.int64), lengths)
            last = (chunks & 0x20) == 0
            last[np.cumsum(lengths)[lengths > 0] - 1] = True  # a string's end ends its count, even a malformed one
            values, ends = _chunk_values(chunks, last)
            owner = chunk_owner[ends]
            pieces.append((_undelta(values, owner), owner))
    for i, r in enumerate(rles):
        if isinstance(r["counts"], list):
            counts = np.asarray(r["counts"], dtype=np.int64)
            pieces.append((counts, np.full(counts.size, i, np.int64)))
    if not pieces:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    counts = np.concatenate([c for c, _ in pieces])
    owner = np.concatenate([o for _, o in pieces])
    if len(pieces) > 1:
        order = np.argsort(owner, kind="stable")
        counts, owner = counts[order], owner[order]
    return counts, owner


def _chunk_values(chunks: Ints, last: NDArray[np.bool_]) -> tuple[Ints, Ints]:
    """The signed values of 5-bit chunks (``last``: the chunks without a continuation bit, which end a value),
    before pycocotools' differences are undone; and the index of each value's last chunk."""
    group = np.concatenate([[0], np.cumsum(last)[:-1]])
    starts = np.flatnonzero(np.concatenate([[True], last[:-1]]))
    position = np.arange(chunks.size) - starts[group]
    values = np.zeros(int(group[-1]) + 1, np.int64)
    np.add.at(values, group, (chunks & 0x1F) << (5 * position))
    ends = np.flatnonzero(last)
    negative = (chunks[ends] & 0x10) != 0
    values[negative] -= np.int64(1) << (5 * (position[ends[negative]] + 1))
    return values, ends


def _raw(counts: str | bytes) -> bytes:
    return counts.encode("ascii") if isinstance(counts, str) else bytes(counts)


def _undelta(values: Ints, owner: Ints) -> Ints:
    """Counts from each mask's third on are differences to the count two before (pycocotools' ``if (m > 2) x +=
    cnts[m - 2]``): running sums along each mask's odd counts and along its even counts from the third."""
    index = np.arange(values.size) - _first_of(owner)
    chain = owner * 3 + np.where(index == 0, 0, np.where(index % 2 == 1, 1, 2))
    order = np.argsort(chain, kind="stable")
    sorted_values = values[order]
    sums = np.cumsum(sorted_values)
    head, group = _groups(chain[order])
    out = np.empty_like(values)
    out[order] = sums - (sums[head] - sorted_values[head])[group]
    return out


def _groups(keys: Ints) -> tuple[Ints, Ints]:
    """For a sorted key array: the position where each run of equal keys starts, and each element's run."""
    new = np.ones(keys.size, bool)
    new[1:] = keys[1:] != keys[:-1]
    return np.flatnonzero(new), np.cumsum(new) - 1


def _first_of(owner: Ints) -> Ints:
    """For each element of a sorted ``owner`` array, the position of its owner's first element."""
    head, group = _groups(owner)
    return head[group]


def hull_points_many(rles: Sequence[RLE]) -> tuple[NDArray[np.float64], Ints]:
    """:func:`hull_points` of every mask at once, reduced to each column's top and bottom: ``(points, owner)``,
    points ``(N, 2)`` (x, y in pixels, origin top-left) sorted by their mask's index ``owner``. Masks without a
    pixel own no point."""
    counts, owner = runs_many(rles)
    if counts.size == 0:
        return np.zeros((0, 2), np.float64), owner
    heights = np.fromiter((int(r["size"][0]) for r in rles), np.int64, len(rles))
    ends = np.cumsum(counts)
    begin = ends - counts
    begin -= begin[_first_of(owner)]
    odd = (np.arange(counts.size) - _first_of(owner)) % 2 == 1
    ones = np.flatnonzero(odd & (counts > 0) & (heights[owner] > 0))
    who, height = owner[ones], heights[owner[ones]]
    first = begin[ones]
    c0, r0 = np.divmod(first, height)
    c1, r1 = np.divmod(first + counts[ones] - 1, height)
    one = c0 == c1
    # runs inside one column, grouped by (mask, column): the group's first run has the column's top, its last the
    # bottom (runs are in column order); runs that wrap into later columns add their own corners
    a_who, a_col, a_top, a_bottom = who[one], c0[one], r0[one], r1[one] + 1
    span = int(a_col.max()) + 2 if a_col.size else 1
    head, _ = _groups(a_who * span + a_col)
    tail = np.append(head[1:], a_who.size) - 1 if head.size else head
    g_who, g_col, g_top, g_bottom = a_who[head], a_col[head], a_top[head], a_bottom[tail]
    w_who, w0, w1, v0, v1 = who[~one], c0[~one], c1[~one], r0[~one], r1[~one]
    top, bottom = np.zeros_like(w0), height[~one]
    corners = [
        (g_who, g_col, g_top), (g_who, g_col + 1, g_top), (g_who, g_col, g_bottom), (g_who, g_col + 1, g_bottom),
        (w_who, w0, v0), (w_who, w0 + 1, v0), (w_who, w0, bottom), (w_who, w0 + 1, bottom),
        (w_who, w1, top), (w_who, w1 + 1, top), (w_who, w1, v1 + 1), (w_who, w1 + 1, v1 + 1),
        (w_who, w0 + 1, top), (w_who, w1, bottom),
    ]  # fmt: skip
    point_owner = np.concatenate([o for o, _, _ in corners])
    xy = np.stack([np.concatenate([x for _, x, _ in corners]), np.concatenate([y for _, _, y in corners])], axis=1)
    order = np.argsort(point_owner, kind="stable")
    return xy[order].astype(np.float64), point_owner[order]
