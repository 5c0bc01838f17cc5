"""The view plan: 31 camera poses on a cap of a view sphere above the tote, aimed at its centre, checked for
reachability and clearance, ordered to keep the arm's joint motion short.

The cap: an icosphere subdivided twice (162 vertices) with a vertex at the zenith; its vertices at elevation ≥ 40°
are 1 + 5 + 5 + 5 + 10 + 5 = 31 (rings at 90°, 74.1°, 63.4°, 58.3°, 46.4°, 42.4°; the next ring lies at 31.7°).
Turning the icosphere about the vertical changes no elevation, so the count holds for every azimuth; ``azimuth_deg``
turns it so that one vertex of the first ring points from the tote toward the arm's base (0) or any other way.

Units: millimetres, radians inside, degrees where a person reads them; poses ``T_a_b`` are 4×4 matrices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
from numpy.typing import NDArray

from capture.cell import Cell
from capture.kinematics import Joints, ik_solutions, joint_distance, joint_frames, nearest_of

VIEWS = 31
MIN_ELEVATION_DEG = 40.0
# the SR300 sees 365 × 275 mm at the aim point from there and 405 × 305 mm at the floor (the tote's inner 400 × 300)
# from the zenith, well within its 0.2–1.5 m range; much further and the far views leave the UR5's reach
DEFAULT_RADIUS_MM = 350.0


@cache
def icosphere(subdivisions: int = 2) -> NDArray[np.float64]:
    """Unit vertices of an icosahedron with a vertex at +z, each face split in four ``subdivisions`` times."""
    t = (1 + math.sqrt(5)) / 2
    verts: list[tuple[float, float, float]] = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t)]
    verts += [(0, -1, -t), (0, 1, -t), (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2)]
    faces += [(10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11)]
    faces += [(6, 2, 10), (8, 6, 7), (9, 8, 1)]
    points = [np.asarray(v, np.float64) / np.linalg.norm(v) for v in verts]
    for _ in range(subdivisions):
        midpoints: dict[tuple[int, int], int] = {}
        new_faces = []
        for a, b, c in faces:
            ab, bc, ca = (_midpoint(points, midpoints, i, j) for i, j in ((a, b), (b, c), (c, a)))
            new_faces += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new_faces
    P = np.array(points)
    # turn vertex 0 onto +z (Rodrigues), then one of its neighbours onto azimuth 0
    v = P[0]
    axis = np.cross(v, [0.0, 0.0, 1.0])
    sin_, cos_ = float(np.linalg.norm(axis)), float(v[2])
    k = axis / sin_
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    P = P @ (np.eye(3) + sin_ * K + (1 - cos_) * K @ K).T
    ring = P[(P[:, 2] < 0.99) & (P[:, 2] > 0.95)]
    a0 = math.atan2(ring[0, 1], ring[0, 0])
    return np.asarray(P @ _rot_z(-a0).T, np.float64)


def _midpoint(points: list[NDArray[np.float64]], made: dict[tuple[int, int], int], a: int, b: int) -> int:
    """The index of the unit vertex halfway between ``a`` and ``b``, added once for both faces of the edge."""
    key = (min(a, b), max(a, b))
    if key not in made:
        m = points[a] + points[b]
        points.append(m / np.linalg.norm(m))
        made[key] = len(points) - 1
    return made[key]


def _rot_z(angle: float) -> NDArray[np.float64]:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def cap_directions(min_elevation_deg: float = MIN_ELEVATION_DEG, azimuth_deg: float = 0.0) -> NDArray[np.float64]:
    """Unit directions from the target to the cameras (z up): the icosphere's vertices at elevation ≥
    ``min_elevation_deg``, sorted by elevation (zenith first) then azimuth, turned by ``azimuth_deg`` about z."""
    P = icosphere(2) @ _rot_z(math.radians(azimuth_deg)).T
    elevation = np.degrees(np.arcsin(np.clip(P[:, 2], -1.0, 1.0)))
    keep = P[elevation >= min_elevation_deg - 1e-9]
    azimuth = np.mod(np.arctan2(keep[:, 1], keep[:, 0]), 2 * math.pi)
    order = np.lexsort((np.round(azimuth, 9), -np.round(keep[:, 2], 9)))
    return keep[order]


def aim(eye_mm: NDArray[np.float64], target_mm: NDArray[np.float64], down: NDArray[np.float64]) -> NDArray[np.float64]:
    """``T_base_cam`` (OpenCV axes: z toward the target, y down the image) of a camera at ``eye_mm`` whose image
    y axis leans toward the horizontal direction ``down`` (a horizontal ``down`` is never along the optical axis of
    a camera above the target)."""
    z = target_mm - eye_mm
    z = z / np.linalg.norm(z)
    y = down - float(np.dot(down, z)) * z
    y = y / np.linalg.norm(y)
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye_mm
    return T


@dataclass(frozen=True)
class PlannedView:
    """One view of the plan. ``index``: its place in the capture order (0-based; unreachable views come last);
    ``sphere_index``: its vertex on the cap (zenith 0, then by elevation and azimuth); ``joints`` (rad) is None when
    the view cannot be taken, and ``reason`` says why."""

    index: int
    sphere_index: int
    elevation_deg: float
    azimuth_deg: float
    T_base_cam: NDArray[np.float64]
    T_base_flange: NDArray[np.float64]
    joints: Joints | None
    reason: str | None

    @property
    def reachable(self) -> bool:
        return self.joints is not None


@dataclass(frozen=True)
class ViewPlan:
    """The ordered views and the joint travel of the tour from the home pose: ``travel_rad`` sums each move's
    largest joint change (what sets a joint move's duration), ``travel_sum_rad`` sums every joint's change."""

    cell: Cell
    radius_mm: float
    views: tuple[PlannedView, ...]
    travel_rad: float
    travel_sum_rad: float

    @property
    def reachable(self) -> list[PlannedView]:
        return [v for v in self.views if v.reachable]


def clearance_problem(q: Joints, cell: Cell) -> str | None:
    """Why joint vector ``q`` hits the tote or the table (None when it does not): the camera and the flange must stay
    ``clearance_mm`` above the tote's rim, the elbow and the wrists (their DH frame origins) above the table."""
    frames = joint_frames(q)
    T_base_flange = frames[-1]
    camera_z = float((T_base_flange @ cell.T_flange_cam)[2, 3])
    for name, z in (("camera", camera_z), ("flange", float(T_base_flange[2, 3]))):
        if z < cell.rim_z_mm + cell.clearance_mm:
            return (
                f"clearance: the {name} would be {z - cell.rim_z_mm:.0f} mm above the tote rim "
                f"(at least {cell.clearance_mm:g} mm needed)"
            )
    for name, T in (("elbow", frames[1]), ("wrist 1", frames[2]), ("wrist 2", frames[3]), ("wrist 3", frames[4])):
        z = float(T[2, 3])
        if z < cell.table_z_mm + cell.clearance_mm:
            return (
                f"clearance: the {name} would be {z - cell.table_z_mm:.0f} mm above the table "
                f"(at least {cell.clearance_mm:g} mm needed)"
            )
    return None


def _candidates(T_base_flange: NDArray[np.float64], cell: Cell) -> tuple[list[Joints], str | None]:
    """The analytic solutions (each angle in [-π, π]) that clear the tote and the table, or why there are none."""
    solutions = ik_solutions(T_base_flange)
    if len(solutions) == 0:
        return [], "out of reach: no inverse kinematics solution for the flange pose"
    cleared, problems = [], []
    for s in solutions:
        problem = clearance_problem(s, cell)  # whole turns of a joint change no link position
        if problem is None:
            cleared.append(s)
        else:
            problems.append(problem)
    if not cleared:
        return [], min(problems, key=problems.count)  # the most frequent problem of the solutions there are
    return cleared, None


def plan_views(
    cell: Cell | None = None,
    radius_mm: float = DEFAULT_RADIUS_MM,
    min_elevation_deg: float = MIN_ELEVATION_DEG,
    azimuth_deg: float = 0.0,
) -> ViewPlan:
    """Plan the cap's views at stand-off ``radius_mm`` from the cell's target (mm), ordered greedily: from the home
    pose, always to the reachable view whose nearest joint solution is the smallest joint move away."""
    cell = cell or Cell()
    if not radius_mm > 0:
        raise ValueError(f"radius_mm: must be positive, got {radius_mm}")
    target = cell.target_mm
    toward_base = -target.copy()
    toward_base[2] = 0.0
    # image y (down) toward the arm: every image is seen as from the arm's side; a tote right above the base has no
    # such side, then base -x stands in
    down = toward_base / n if (n := float(np.linalg.norm(toward_base))) > 1e-6 else np.array([-1.0, 0.0, 0.0])
    # the cap's azimuth 0 points from the tote toward the base
    base_azimuth = math.degrees(math.atan2(down[1], down[0]))
    directions = cap_directions(min_elevation_deg, base_azimuth + azimuth_deg)
    T_cam_flange = np.linalg.inv(cell.T_flange_cam)
    pending: dict[int, tuple[NDArray[np.float64], NDArray[np.float64], list[Joints]]] = {}
    unreachable: list[tuple[int, NDArray[np.float64], NDArray[np.float64], str]] = []
    for i, d in enumerate(directions):
        T_base_cam = aim(target + radius_mm * d, target, down)
        T_base_flange = T_base_cam @ T_cam_flange
        candidates, reason = _candidates(T_base_flange, cell)
        if candidates:
            pending[i] = (T_base_cam, T_base_flange, candidates)
        else:
            unreachable.append((i, T_base_cam, T_base_flange, reason or "unreachable"))
    ordered: list[tuple[int, NDArray[np.float64], NDArray[np.float64], Joints | None, str | None]] = []
    current = np.asarray(cell.home_joints, np.float64)
    travel = travel_sum = 0.0
    while pending:
        best_i, best_q, best_d = -1, None, math.inf
        for i, (_, _, candidates) in pending.items():
            q = nearest_of(candidates, current)
            if q is not None and joint_distance(q, current) < best_d:
                best_i, best_q, best_d = i, q, joint_distance(q, current)
        if best_q is None:  # no candidate fits the joint limits from here
            for i, (T_cam, T_flange, _) in pending.items():
                unreachable.append((i, T_cam, T_flange, "joint limits: every solution breaks them"))
            break
        T_cam, T_flange, _ = pending.pop(best_i)
        travel += best_d
        travel_sum += float(np.sum(np.abs(best_q - current)))
        ordered.append((best_i, T_cam, T_flange, best_q, None))
        current = best_q
    ordered += [(i, T_cam, T_flange, None, reason) for i, T_cam, T_flange, reason in sorted(unreachable, key=_first)]
    views = []
    for index, (i, T_cam, T_flange, q, reason) in enumerate(ordered):
        d = directions[i]
        views.append(
            PlannedView(
                index=index,
                sphere_index=i,
                elevation_deg=math.degrees(math.asin(max(-1.0, min(1.0, float(d[2]))))),
                azimuth_deg=(math.degrees(math.atan2(d[1], d[0])) - base_azimuth) % 360.0 if d[2] < 1 - 1e-9 else 0.0,
                T_base_cam=T_cam,
                T_base_flange=T_flange,
                joints=q,
                reason=reason,
            )
        )
    return ViewPlan(cell, radius_mm, tuple(views), travel, travel_sum)


def _first(item: tuple[int, object, object, str]) -> int:
    return item[0]
