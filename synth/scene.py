"""Sampling a synthetic scene: which products, brand up or down, where they drop, the light; then settling."""

from __future__ import annotations

import colorsys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from synth.physics import Body, settle
from synth.poses import brand_rotation, half_height


@dataclass(frozen=True)
class ProductShape:
    slug: str
    shape: str
    size_mm: dict[str, float]
    brand_region: Mapping[str, Any] | None


@dataclass(frozen=True)
class SceneObject:
    slug: str
    instance: int
    T_world_obj: NDArray[np.float64]
    brand_facing: str


@dataclass(frozen=True)
class SceneSpec:
    objects: list[SceneObject]
    light_rgb: tuple[float, float, float]
    light_intensity: float


def sample_scene(
    products: list[ProductShape],
    rng: np.random.Generator,
    objects: int,
    tote_mm: tuple[float, float, float],
    duplicates: bool = False,
    brand_down: float = 0.0,
    one_product: bool = False,
) -> SceneSpec:
    """Drop ``objects`` products (with repeats if ``duplicates``; copies of one product if ``one_product``) into
    the tote and settle them.

    Each is turned brand up, or down with probability ``brand_down``, yawed at random and dropped from a stack
    of heights so that nothing starts inside anything. Light: random hue at low saturation, random intensity.
    """
    if not duplicates and objects > len(products):
        raise ValueError(f"objects: {objects} distinct products asked, the catalog has {len(products)}")
    chosen = (
        [int(rng.integers(len(products)))] * objects
        if one_product
        else rng.choice(len(products), size=objects, replace=duplicates)
    )
    length, width, _ = tote_mm
    bodies, facings = [], []
    z = 0.0
    for idx in chosen:
        p = products[int(idx)]
        facing = "down" if rng.random() < brand_down else "up"
        R = brand_rotation(
            p.shape, p.brand_region or {"face": "front", "u0": 0, "u1": 1}, facing, float(rng.uniform(-180, 180))
        )
        half = half_height(p.shape, p.size_mm, R)
        reach = max(p.size_mm.values()) / 2
        x = float(rng.uniform(-length / 2 + reach, length / 2 - reach)) if length > 2 * reach else 0.0
        y = float(rng.uniform(-width / 2 + reach, width / 2 - reach)) if width > 2 * reach else 0.0
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = (x, y, z + half + 5.0)
        z += 2 * half + 5.0
        bodies.append(Body(p.shape, p.size_mm, T))
        facings.append(facing)
    rest = settle(bodies, tote_mm)
    scene_objects = []
    for n, (idx, T, facing) in enumerate(zip(chosen, rest, facings, strict=True), start=1):
        p = products[int(idx)]
        # physics may flip an object: record where the brand ended up, not where it was asked to be
        scene_objects.append(SceneObject(p.slug, n, T, _facing(p, T, facing)))
    hue = float(rng.uniform(0, 1))
    light = colorsys.hsv_to_rgb(hue, float(rng.uniform(0.0, 0.35)), 1.0)
    return SceneSpec(scene_objects, (light[0], light[1], light[2]), float(rng.uniform(2.0, 5.0)))


def _facing(p: ProductShape, T: NDArray[np.float64], asked: str) -> str:
    from synth.poses import brand_axes

    if p.brand_region is None:
        return asked
    n, _, _ = brand_axes(p.shape, p.brand_region)
    return "up" if float((T[:3, :3] @ n)[2]) > 0 else "down"
