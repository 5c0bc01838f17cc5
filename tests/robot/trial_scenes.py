"""Scenes of the simulated cell for the trial tests: the demo catalog as the cell's products, objects set at rest
with their brand name facing up or down, stored poses read back, ground-truth_perceiver perception, trial specs."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from capture.hardware import Intrinsics
from robot.cell_scene import CellObject, CellProduct
from robot.perception import GroundTruthPerceiver, Perceiver, Perception
from robot.sim_camera import CellCamera
from robot.sim_trial_run import TrialSpec
from robot.trial_record import Method
from synth.poses import brand_rotation, resting_pose
from synth.products import demo_catalog

CATALOG = {
    p.slug: CellProduct(p.slug, p.shape, p.size_mm, p.brand_region.as_dict(), p.barcode_region.as_dict(), p.faces)
    for p in demo_catalog()
}
GEOMETRY = {slug: p.geometry for slug, p in CATALOG.items()}


def resting_object(instance: int, slug: str, facing: str, x: float, y: float, yaw: float) -> CellObject:
    p = CATALOG[slug]
    assert p.brand_region is not None
    R = brand_rotation(p.shape, p.brand_region, facing, yaw)
    return CellObject(instance, p, resting_pose(p.shape, dict(p.size_mm), R, x, y))


def stored_pose(rows: Sequence[Sequence[float]]) -> np.ndarray:
    """A stored pose's top three rows (rounded) as a 4 × 4 pose, the rotation made orthonormal again."""
    T = np.eye(4)
    T[:3] = rows
    T[:3, :3] = np.linalg.svd(T[:3, :3])[0] @ np.linalg.svd(T[:3, :3])[2]
    return T


def truth_perceiver(camera: CellCamera, slugs: Mapping[int, str]) -> Perceiver:
    return GroundTruthPerceiver(camera.ground_truth, dict(slugs))


def clutter_spec(method: Method, instance: int, facing: str = "up", bin_name: str = "A1") -> TrialSpec:
    return TrialSpec(method, "s", "clutter-3", instance, facing, bin_name, 0, "truth")


class CopiesAlike:
    """A brand-name and object FCN's view of a scene: no instances (copies of a product look alike), and copy
    ``favoured``'s brand name the most confident."""

    def __init__(self, truth: Perceiver, favoured: int) -> None:
        self.truth, self.favoured = truth, favoured

    def perceive(self, colour: np.ndarray, depth_mm: np.ndarray, intrinsics: Intrinsics) -> Perception:
        seen = self.truth.perceive(colour, depth_mm, intrinsics)
        brands = tuple(
            dataclasses.replace(b, instance=None, score=0.9 if b.instance == self.favoured else 0.6)
            for b in seen.brands
        )
        return Perception(brands, tuple(dataclasses.replace(o, instance=None) for o in seen.objects))
