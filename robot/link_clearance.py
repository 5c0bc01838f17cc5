"""Whether an arm's links stay clear of the cell's static boxes (table, totes, shelf) at every planned waypoint.

The links are the capsules the simulation draws (:func:`robot.cell_boxes.link_radii_mm`): DH link i runs from
frame i-1's origin to frame i's. Each capsule is covered by spheres along its axis, spaced at most half its radius
apart, and each sphere's radius grown by the most the spheres' union falls short of the capsule (the scallop depth,
3% of the radius), so the test never misses a touch; it may call a touch up to that depth early. A sphere touches a
box when the distance from its centre to the box (0 inside) is below its radius. Vectorised over waypoints, spheres
and boxes: a few hundred waypoints cost a few milliseconds. The tool beyond the flange is not a link: the tote's
rim check (:mod:`robot.reach`) sweeps it. What the tool holds can be: :meth:`LinkClearance.carrying` adds spheres
fixed to the flange covering a held product (:func:`box_spheres`), checked as a seventh link (a product swung
through a shelf board on the way to its bin is knocked out of the fingers: replayed baseline picks).

Units: mm; frames: the arm's DH base (``T_base_i`` from :func:`robot.arms.fk_batch`), the boxes in the world.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from capture.kinematics import URModel
from robot.arms import fk_batch
from robot.brand_pose import check_pose
from robot.cell_boxes import CellBox, link_radii_mm

PAYLOAD_LINK = 7  # a held product's spheres, fixed to the flange (DH frame 6), report as this link
SPHERE_CELL_MM = 20.0  # a held product is covered by spheres each round a cell at most this big


def box_spheres(half_mm: Sequence[float], T_flange_box: NDArray[np.float64]) -> NDArray[np.float64]:
    """Spheres (K, 4: centre x, y, z in the flange frame and radius, mm) whose union covers a box of half sizes
    ``half_mm`` at ``T_flange_box``: the box cut into cells at most ``SPHERE_CELL_MM`` on a side, one sphere round
    each cell on its surface (the interior ones add nothing); they reach past the faces by the sphere's radius less
    half the cell's side: 7 mm for 20 mm cubes, at most ``SPHERE_CELL_MM`` · (√3 / 2 − 1 / 4) (12 mm, a side cut
    into cells just over 10 mm)."""
    half = np.asarray(half_mm, np.float64)
    if half.shape != (3,) or not np.all(np.isfinite(half)) or not np.all(half > 0):
        raise ValueError(f"half_mm: three finite sizes > 0 mm expected, got {list(np.ravel(half_mm))}")
    T = check_pose(T_flange_box, "T_flange_box")
    counts = np.maximum(1, np.ceil(2 * half / SPHERE_CELL_MM)).astype(int)
    cell = 2 * half / counts
    grid = np.stack(np.meshgrid(*(np.arange(n) for n in counts), indexing="ij"), axis=-1).reshape(-1, 3)
    surface = np.any((grid == 0) | (grid == counts - 1), axis=1)
    centres = (grid[surface] + 0.5) * cell - half
    radius = float(np.linalg.norm(cell / 2))
    world = centres @ T[:3, :3].T + T[:3, 3]
    return np.hstack([world, np.full((len(world), 1), radius)])


def arm_boxes(
    name: str,
    model: URModel,
    T_world_base: NDArray[np.float64],
    joints: Sequence[float] | NDArray[np.float64],
    tool_mm: tuple[float, float],
    *,
    links: bool = True,
) -> list[CellBox]:
    """An arm standing still at ``joints`` (rad) as boxes (mm, world): each DH link's capsule in the box round it
    (its radius from :func:`robot.cell_boxes.link_radii_mm`; ``links=False``: none), and the tool, ``tool_mm`` =
    (length along the flange's z, radius), in the box round that; named "``name`` link i" and "``name`` tool"."""
    T_base = check_pose(T_world_base, "T_world_base")
    frames = T_base @ fk_batch(np.asarray(joints, np.float64), model)[0]  # (6, 4, 4): T_world_i
    origins = np.concatenate([T_base[None, :3, 3], frames[:, :3, 3]])
    length, radius = tool_mm
    tip = frames[5, :3, 3] + frames[5, :3, 2] * length
    segments = [*zip(origins[:-1], origins[1:], link_radii_mm(model), strict=True), (origins[-1], tip, radius)]
    out = []
    for k, (a, b, r) in enumerate(segments):
        if k < 6 and not links:
            continue
        axis = b - a
        span = float(np.linalg.norm(axis))
        z = axis / span if span > 1e-9 else np.array([0.0, 0.0, 1.0])
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        T = np.eye(4)
        T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
        T[:3, 3] = (a + b) / 2
        what = f"link {k + 1}" if k < 6 else "tool"
        out.append(CellBox(f"{name} {what}", (r, r, span / 2 + r), T))
    return out


@dataclass(frozen=True)
class LinkHit:
    """The first touch along a path: the waypoint's index, the DH link (1..6), the box's name and how deep (mm)
    the link's capsule reaches into it."""

    waypoint: int
    link: int
    box: str
    depth_mm: float

    def what(self) -> str:
        """ "link 3 would hit the cluttered_tote +y wall (6 mm into it)"; link 7 is what the tool holds."""
        part = "the held product" if self.link == PAYLOAD_LINK else f"link {self.link}"
        return f"{part} would hit the {self.box} ({self.depth_mm:.0f} mm into it)"

    def describe(self, arm: str, waypoints: int) -> str:
        return f"{arm} waypoint {self.waypoint}/{waypoints}: {self.what()}"


class LinkClearance:
    """The links of ``model`` (based at ``T_world_base``, mm) against ``boxes``; ``margin_mm`` more clearance
    than touching is asked for. ``radii_mm`` per link 1..6 default to the simulation's."""

    def __init__(
        self,
        model: URModel,
        T_world_base: NDArray[np.float64],
        boxes: Sequence[CellBox],
        *,
        radii_mm: Sequence[float] | None = None,
        margin_mm: float = 0.0,
    ) -> None:
        radii = tuple(float(r) for r in radii_mm) if radii_mm is not None else link_radii_mm(model)
        if len(radii) != 6 or not all(math.isfinite(r) and r > 0 for r in radii):
            raise ValueError(f"radii_mm: 6 finite radii > 0 mm expected, got {list(radii)}")
        if not (math.isfinite(margin_mm) and margin_mm >= 0):
            raise ValueError(f"margin_mm: a finite clearance ≥ 0 mm, got {margin_mm}")
        self.model = model
        self._T_world_base = check_pose(T_world_base, "T_world_base")
        # spheres: (link index 0..5, fraction along the link) with the link's radius
        lengths = [math.hypot(a, d) for a, d in zip(model.a_mm, model.d_mm, strict=True)]
        links, fractions, sphere_r = [], [], []
        for i, (length, r) in enumerate(zip(lengths, radii, strict=True)):
            n = max(1, math.ceil(length / (r / 2)))
            grown = math.hypot(r, length / n / 2)  # the spheres' union contains the capsule
            for k in range(n + 1):
                links.append(i)
                fractions.append(k / n)
                sphere_r.append(grown + margin_mm)
        self._link = np.array(links)
        self._fraction = np.array(fractions)[None, :, None]
        self._radius = np.array(sphere_r)
        self._margin_mm = margin_mm
        self._payload = np.zeros((0, 3))  # spheres' centres in the flange frame (carrying)
        self._set_boxes(boxes)

    def _set_boxes(self, boxes: Sequence[CellBox]) -> None:
        self.boxes = tuple(boxes)
        if self.boxes:
            T_box_world = np.linalg.inv(np.stack([b.T_world_box for b in self.boxes]))
            self._R = T_box_world[:, :3, :3]  # (B, 3, 3)
            self._t = T_box_world[:, :3, 3]  # (B, 3)
            self._half = np.array([b.half_mm for b in self.boxes])  # (B, 3)
            # a sphere further from a box's centre than the box's half diagonal plus its radius cannot touch it
            self._centre = np.stack([b.T_world_box[:3, 3] for b in self.boxes])  # (B, 3)
            self._reach = np.linalg.norm(self._half, axis=1)  # (B,)

    def among(self, boxes: Sequence[CellBox]) -> LinkClearance:
        """A copy that also checks against ``boxes`` (the other arm where it stands: :func:`arm_boxes`)."""
        out = copy.copy(self)
        out._set_boxes((*self.boxes, *boxes))
        return out

    def carrying(self, spheres_flange: NDArray[np.float64]) -> LinkClearance:
        """A copy that also checks ``spheres_flange`` (K, 4: centres in the flange frame and radii, mm; see
        :func:`box_spheres`) against the boxes: the arm with a product in its tool."""
        spheres = np.asarray(spheres_flange, np.float64)
        if spheres.ndim != 2 or spheres.shape[1] != 4 or not np.all(np.isfinite(spheres)) or np.any(spheres[:, 3] <= 0):
            raise ValueError(f"spheres_flange: (K, 4) finite centres and radii > 0 mm expected, got {spheres.shape}")
        out = copy.copy(self)
        out._payload = spheres[:, :3]
        out._radius = np.concatenate([self._radius[: len(self._link)], spheres[:, 3] + self._margin_mm])
        return out

    def first_hit(self, frames: NDArray[np.float64]) -> LinkHit | None:
        """The first waypoint at which a link touches a box, or None. ``frames``: (N, 6, 4, 4) ``T_base_i`` of
        every DH frame at each waypoint."""
        frames = np.asarray(frames, np.float64)
        if frames.ndim != 4 or frames.shape[1:] != (6, 4, 4):
            raise ValueError(f"frames: expected (N, 6, 4, 4) DH frames (mm), got shape {frames.shape}")
        if not np.all(np.isfinite(frames)):
            raise ValueError("frames: NaN or infinite entries (joints that are not numbers?)")
        if not self.boxes:
            return None
        n = len(frames)
        origins = np.concatenate([np.zeros((n, 1, 3)), frames[:, :, :3, 3]], axis=1)  # frames 0..6 in the base
        origins = origins @ self._T_world_base[:3, :3].T + self._T_world_base[:3, 3]
        start, end = origins[:, self._link], origins[:, self._link + 1]
        centres = start + (end - start) * self._fraction  # (N, S, 3) world
        if len(self._payload):
            flange = frames[:, 5]  # T_base_6
            held = np.einsum("nij,kj->nki", flange[:, :3, :3], self._payload) + flange[:, None, :3, 3]
            held = held @ self._T_world_base[:3, :3].T + self._T_world_base[:3, 3]
            centres = np.concatenate([centres, held], axis=1)
        points = centres.reshape(-1, 3)
        radius = np.tile(self._radius, n)
        # near pairs first (one product for all), the exact distance only for them
        gap = (
            (points**2).sum(axis=1)[:, None]
            - 2 * points @ self._centre.T
            + (self._centre**2).sum(axis=1)[None, :]
            - (self._reach[None, :] + radius[:, None]) ** 2
        )
        p, b = np.nonzero(gap < 0)
        if len(p) == 0:
            return None
        local = np.einsum("kij,kj->ki", self._R[b], points[p]) + self._t[b]
        outside = np.maximum(np.abs(local) - self._half[b], 0.0)
        depth = radius[p] - np.linalg.norm(outside, axis=1)  # > 0: touching
        touching = np.nonzero(depth > 0)[0]
        if len(touching) == 0:
            return None
        spheres = len(self._radius)
        k = int(p[touching].min() // spheres)  # the first waypoint touching
        at = touching[p[touching] // spheres == k]
        worst = int(at[np.argmax(depth[at])])
        index = p[worst] % spheres
        link = int(self._link[index]) + 1 if index < len(self._link) else PAYLOAD_LINK
        return LinkHit(k, link, self.boxes[b[worst]].name, float(depth[worst]))


__all__ = ["PAYLOAD_LINK", "LinkClearance", "LinkHit", "arm_boxes", "box_spheres"]
