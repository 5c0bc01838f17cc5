"""Texture atlases: all faces of a product in one image, so a product draws with one texture and one call.

A pyrender pass costs a fraction of a millisecond of Python for every primitive it draws; six faces a box made
that most of a pass's time with seven products in the tote. Every face keeps its own resolution (region edges
land where they did) and a gutter of its own edge texels, so bilinear and mipmapped sampling at a face's
edge reads the face and not its neighbour.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

GUTTER_PX = 16  # edge texels repeated around each face: clean sampling down to mip level 4


@dataclass(frozen=True)
class Slot:
    """Where a face lies in the atlas: its top-left texel (x0, y0) and size (w, h), atlas size (W, H)."""

    x0: int
    y0: int
    w: int
    h: int
    atlas_w: int
    atlas_h: int

    def uv(self, face_uv: NDArray[np.float32]) -> NDArray[np.float32]:
        """Face texture coordinates (u right, v up the face: pyrender uploads rows bottom first) → the atlas's."""
        u = (self.x0 + face_uv[:, 0] * self.w) / self.atlas_w
        row = self.y0 + (1.0 - face_uv[:, 1]) * self.h
        return np.stack([u, 1.0 - row / self.atlas_h], axis=1).astype(np.float32)


def pack(images: dict[str, NDArray[np.uint8]]) -> tuple[NDArray[np.uint8], dict[str, Slot]]:
    """Shelf-pack the faces (name → (h, w, c) image) with gutters; returns the atlas and every face's slot."""
    sizes = {name: (img.shape[1] + 2 * GUTTER_PX, img.shape[0] + 2 * GUTTER_PX) for name, img in images.items()}
    width = max(max(w for w, _ in sizes.values()), math.ceil(math.sqrt(sum(w * h for w, h in sizes.values()))))
    places: dict[str, tuple[int, int]] = {}
    x = y = shelf = 0
    for name in sorted(sizes, key=lambda n: (-sizes[n][1], n)):  # tallest first: shelves waste little height
        w, h = sizes[name]
        if x + w > width:
            x, y, shelf = 0, y + shelf, 0
        places[name] = (x, y)
        x, shelf = x + w, max(shelf, h)
    height = y + shelf
    channels = next(iter(images.values())).shape[2]
    atlas = np.zeros((height, width, channels), dtype=np.uint8)
    slots = {}
    for name, img in images.items():
        px, py = places[name]
        padded = cv2.copyMakeBorder(img, GUTTER_PX, GUTTER_PX, GUTTER_PX, GUTTER_PX, cv2.BORDER_REPLICATE)
        atlas[py : py + padded.shape[0], px : px + padded.shape[1]] = padded.reshape(
            padded.shape[0], padded.shape[1], -1
        )
        slots[name] = Slot(px + GUTTER_PX, py + GUTTER_PX, img.shape[1], img.shape[0], width, height)
    return atlas, slots
