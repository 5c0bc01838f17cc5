"""Product texture atlases: every face lands whole, with a gutter of its own edge, where its slot says."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from synth.atlas import GUTTER_PX, pack


def faces() -> dict[str, NDArray[np.uint8]]:
    rng = np.random.default_rng(4)
    sizes = {
        "front": (40, 90),
        "back": (40, 90),
        "top": (60, 90),
        "bottom": (60, 90),
        "left": (40, 60),
        "right": (40, 61),
    }
    return {name: rng.integers(0, 255, (h, w, 4), dtype=np.uint8) for name, (h, w) in sizes.items()}


def test_every_face_is_in_its_slot_with_its_edges_repeated_around() -> None:
    images = faces()
    atlas, slots = pack(images)
    for name, image in images.items():
        slot = slots[name]
        assert np.array_equal(atlas[slot.y0 : slot.y0 + slot.h, slot.x0 : slot.x0 + slot.w], image), name
        left_gutter = atlas[slot.y0 : slot.y0 + slot.h, slot.x0 - GUTTER_PX : slot.x0]
        assert np.array_equal(left_gutter, np.repeat(image[:, :1], GUTTER_PX, axis=1)), name


def test_slots_with_their_gutters_do_not_overlap() -> None:
    _, slots = pack(faces())
    boxes = [
        (s.x0 - GUTTER_PX, s.y0 - GUTTER_PX, s.x0 + s.w + GUTTER_PX, s.y0 + s.h + GUTTER_PX) for s in slots.values()
    ]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]


def test_face_coordinates_map_onto_the_slot() -> None:
    """Face (u, v) with v up the face (pyrender uploads rows bottom first) → atlas texels of that face."""
    images = faces()
    atlas, slots = pack(images)
    slot = slots["top"]
    corners = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], dtype=np.float32)  # top-left, top-right, ...
    uv = slot.uv(corners)
    h, w = atlas.shape[:2]
    px = np.stack([uv[:, 0] * w, (1.0 - uv[:, 1]) * h], axis=1)  # atlas pixel coordinates, rows down
    assert np.allclose(px[0], [slot.x0, slot.y0]) and np.allclose(px[2], [slot.x0 + slot.w, slot.y0 + slot.h])
