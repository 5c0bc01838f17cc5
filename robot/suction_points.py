"""Suction points from depth: surface normals, flatness and distance from edges inside an object's mask, ranked.

The paper's rule (Sec. IV-2): "For picking with the vacuum gripper, we search and filter the area in the affordance
map where the surface normal is vertical to the tote and the curvature is lower than the threshold as the final
picking point." And for a brand name that cannot be seen (Sec. V-2, BN invisible): "Affordance prediction is based on
object segmentations and the surface normal of the point cloud to determine a picking point where there should not
be object edges or boundaries." Its failures (Fig. 7): suction "close to the unflattened surfaces of cylinder, and
edge of cuboid objects".

Per pixel of the mask with depth, over a square window as wide as the suction cup (converted to pixels at the
mask's median depth), the window's points of the same mask are fitted by local PCA: the normal is the eigenvector of
the smallest eigenvalue (turned toward the camera), the curvature is the surface variation λ0 / (λ0 + λ1 + λ2)
(Pauly et al. 2002: 0 on a plane, 1/3 at most; on a cylinder of radius r seen over a window of half-width a it is
about a² / (30 r²)). ``edge_mm`` is the distance from the nearest edge, converted to mm at the pixel's depth: an edge
is a pixel outside the mask, without depth, across a depth jump from a neighbour, or on a crease (curvature over
``crease_curvature``); the image border counts as an edge (the object may go on beyond it).

Candidates: normal within ``max_tilt_deg`` of world up (``T_world_cam`` gives world), curvature under
``max_curvature``. Their score, in [0, 1]:

    score = (1 − curvature / max_curvature) · min(1, edge_mm / edge_full_mm) · 1 / (1 + centre_mm / centre_scale_mm)
            · (1 − tilt / max_tilt)⁴

flatness times room around the cup (full once the point is ``edge_full_mm`` from every edge) times a mild pull toward
the centroid of the candidates (``centre_mm`` away in 3-D: on a box's top face its centre), which a long lift
prefers, times how level the normal is (1 straight up, 0 at ``max_tilt_deg``; steep near level, where a cylinder's
top line is a few degrees from its flanks): "the surface normal is vertical to the tote" ranks as well as filters.
A flat face is equally level all over, so on a box this only ranks one face against another; on a lying cylinder
it puts the cup on the top line, where the lip seals all round — the candidates' centroid lies off that line
whenever the camera sees more of one flank, and a cup pressed on a flank pushes the cylinder rolling (the paper's
Fig. 7a failure). The top ``k`` are taken greedily, each at least a cup diameter from those taken.

Units: millimetres; pixels as in :mod:`robot.brand_pose` (centre of pixel (i, j) at (j + 0.5, i + 0.5)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from capture.hardware import Intrinsics
from robot.brand_pose import camera_points, check_depth, check_pose, pixel_rays
from robot.grasps import PRE_GRASP_MM, WORLD_UP, CylinderPart, ToolPart, translation

MIN_WINDOW_PX = 5
MIN_WINDOW_SHARE = 0.5  # a window less than half filled by the mask's points gives no trustworthy normal
AXIS_RADIUS_MM = 40.0  # how far around a suction point the normals say which way the surface curves
AXIS_MAX_TURN_DEG = 60.0  # normals turned further from the point's belong to another face (a cylinder's end cap)
# the normals' second largest moment, as a share of all: a cylinder seen over ±30° of its round gives about 0.1,
# a flat face with depth noise well under 0.01
AXIS_MIN_SPREAD = 0.02


@dataclass(frozen=True)
class SuctionParams:
    """Thresholds and weights (module docstring): ``window_mm`` the cup's diameter (the fitted neighbourhood and
    the spacing of the top ``k``), ``max_tilt_deg`` from world up, ``max_curvature`` and ``crease_curvature`` as
    surface variation, ``jump_mm`` between neighbouring pixels, ``edge_full_mm`` and ``centre_scale_mm`` of the
    score, ``top_k`` points returned, ``depth_scale_mm`` per depth unit."""

    window_mm: float = 20.0
    max_tilt_deg: float = 20.0
    max_curvature: float = 0.01
    crease_curvature: float = 0.03
    jump_mm: float = 8.0
    edge_full_mm: float = 20.0
    centre_scale_mm: float = 100.0
    top_k: int = 5
    depth_scale_mm: float = 1.0

    def __post_init__(self) -> None:
        for name in ("window_mm", "max_curvature", "crease_curvature", "jump_mm", "edge_full_mm", "centre_scale_mm"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be positive, got {getattr(self, name)}")
        if not 0 < self.max_tilt_deg < 90:
            raise ValueError(f"max_tilt_deg: in (0, 90), got {self.max_tilt_deg}")
        if self.top_k < 1:
            raise ValueError(f"top_k: at least 1, got {self.top_k}")


@dataclass(frozen=True, eq=False)
class SuctionPoint:
    """A ranked suction point: its pixel ``px`` = (column, row), ``T_world_point`` (mm: origin on the locally fitted
    surface, z the outward normal, x world x projected onto the surface), the normal (unit, world), the curvature
    (surface variation), the distance from the nearest edge (mm), the tilt from world up (degrees) and the score."""

    px: tuple[int, int]
    T_world_point: NDArray[np.float64]
    normal: NDArray[np.float64]
    curvature: float
    edge_mm: float
    tilt_deg: float
    score: float


@dataclass(frozen=True, eq=False)
class SurfaceMaps:
    """Per pixel (H, W) of the mask: normals in the camera frame (NaN outside), curvature, edge distance (mm),
    and the mask's pixels that had a normal."""

    normals_cam: NDArray[np.float64]
    centres_cam: NDArray[np.float64]
    curvature: NDArray[np.float64]
    edge_mm: NDArray[np.float64]
    valid: NDArray[np.bool_]
    window_px: int


def _box_sum(image: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    return np.asarray(
        cv2.boxFilter(image, cv2.CV_64F, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT), np.float64
    )


def smallest_eigenpairs(cov: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The smallest eigenvalue and its unit eigenvector of each symmetric 3×3 matrix (n, 3, 3), in closed form
    (the trigonometric solution of the characteristic cubic; the vector as the largest cross product of two rows
    of A − λI): ten times faster than a batched ``eigh`` on thousands of small matrices, and as exact here, where
    the smallest eigenvalue lies well below the other two."""
    q = np.trace(cov, axis1=1, axis2=2) / 3.0
    off = cov[:, 0, 1] ** 2 + cov[:, 0, 2] ** 2 + cov[:, 1, 2] ** 2
    diag = (cov[:, 0, 0] - q) ** 2 + (cov[:, 1, 1] - q) ** 2 + (cov[:, 2, 2] - q) ** 2
    p = np.sqrt((diag + 2.0 * off) / 6.0)
    safe = np.where(p > 1e-12, p, 1.0)
    B = (cov - q[:, None, None] * np.eye(3)) / safe[:, None, None]
    r = np.clip(np.linalg.det(B) / 2.0, -1.0, 1.0)
    smallest = np.where(p > 1e-12, q + 2.0 * p * np.cos(np.arccos(r) / 3.0 + 2.0 * math.pi / 3.0), q)
    M = cov - smallest[:, None, None] * np.eye(3)
    crosses = np.stack([np.cross(M[:, 0], M[:, 1]), np.cross(M[:, 0], M[:, 2]), np.cross(M[:, 1], M[:, 2])], 1)
    lengths = np.linalg.norm(crosses, axis=2)
    best = np.argmax(lengths, axis=1)
    rows = np.arange(len(cov))
    vector = crosses[rows, best] / np.maximum(lengths[rows, best], 1e-300)[:, None]
    return smallest, vector


def window_px(z_mm: NDArray[np.float64], mask: NDArray[np.bool_], intrinsics: Intrinsics, window_mm: float) -> int:
    """The cup's diameter in pixels (odd, at least ``MIN_WINDOW_PX``) at the mask's median depth."""
    median_z = float(np.median(z_mm[mask & np.isfinite(z_mm)]))
    return max(MIN_WINDOW_PX, round(window_mm * intrinsics.fx / median_z) | 1)


def surface_maps(
    z_mm: NDArray[np.float64], intrinsics: Intrinsics, mask: NDArray[np.bool_], params: SuctionParams
) -> SurfaceMaps:
    """Local PCA over the cup-sized window at every mask pixel (moments by box filters), and the edge distance."""
    points = camera_points(z_mm, intrinsics)
    use = mask & np.isfinite(z_mm)
    k = window_px(z_mm, mask, intrinsics, params.window_mm)
    origin = np.nanmean(points[use], axis=0)  # moments about a nearby point keep the variances' digits
    p = np.where(use[..., None], points - origin, 0.0)
    count = _box_sum(use.astype(np.float64), k)
    first = [_box_sum(p[..., i], k) for i in range(3)]
    second = {(i, j): _box_sum(p[..., i] * p[..., j], k) for i in range(3) for j in range(i, 3)}
    valid = use & (count >= MIN_WINDOW_SHARE * k * k)
    n = np.maximum(count[valid], 1.0)
    mean = np.stack([f[valid] / n for f in first], axis=-1)
    cov = np.empty((len(n), 3, 3))
    for (i, j), s in second.items():
        cov[:, i, j] = cov[:, j, i] = s[valid] / n - mean[:, i] * mean[:, j]
    smallest, normal = smallest_eigenpairs(cov)
    centre = mean + origin
    normal[np.einsum("ij,ij->i", normal, centre) > 0] *= -1  # toward the camera
    curvature = np.clip(smallest, 0.0, None) / np.maximum(np.trace(cov, axis1=1, axis2=2), 1e-12)

    h, w = z_mm.shape
    normals = np.full((h, w, 3), np.nan)
    centres = np.full((h, w, 3), np.nan)
    curv = np.full((h, w), np.nan)
    normals[valid], centres[valid], curv[valid] = normal, centre, curvature
    # edges: outside the mask or without depth, a depth jump to a 4-neighbour, a crease
    surface = valid & ~(curv > params.crease_curvature)
    zf = np.where(use, z_mm, np.nan)
    for axis in (0, 1):
        step = np.abs(np.diff(zf, axis=axis)) > params.jump_mm
        if axis == 0:
            surface[1:] &= ~step
            surface[:-1] &= ~step
        else:
            surface[:, 1:] &= ~step
            surface[:, :-1] &= ~step
    padded = np.pad(surface.astype(np.uint8), 1)  # the image border is an edge
    distance_px = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    edge_mm = np.where(valid, distance_px * z_mm / intrinsics.fx, np.nan)
    return SurfaceMaps(normals, centres, curv, edge_mm, valid, k)


def _checked(
    depth_mm: NDArray[np.generic], intrinsics: Intrinsics, mask: NDArray[np.bool_], params: SuctionParams
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    z = check_depth(depth_mm, intrinsics, params.depth_scale_mm)
    mask = np.asarray(mask)
    if mask.shape != z.shape or mask.dtype != np.bool_:
        raise ValueError(f"mask: expected a boolean mask of shape {z.shape}, got {mask.dtype} {mask.shape}")
    return z, mask


def _cropped_maps(
    z: NDArray[np.float64], intrinsics: Intrinsics, mask: NDArray[np.bool_], params: SuctionParams
) -> tuple[SurfaceMaps, Intrinsics, tuple[int, int]]:
    """:func:`surface_maps` over the mask's bounding box padded by a window (the pad holds no mask pixel, so the
    crop's border is an edge only where the image's is): tens of times fewer pixels than the view. With the crop's
    intrinsics and its top-left pixel (column, row) in the view."""
    pad = window_px(z, mask, intrinsics, params.window_mm)
    rows, cols = np.nonzero(mask)
    y0, x0 = max(0, int(rows.min()) - pad), max(0, int(cols.min()) - pad)
    y1, x1 = min(z.shape[0], int(rows.max()) + 1 + pad), min(z.shape[1], int(cols.max()) + 1 + pad)
    crop = Intrinsics(intrinsics.fx, intrinsics.fy, intrinsics.cx - x0, intrinsics.cy - y0, x1 - x0, y1 - y0)
    return surface_maps(z[y0:y1, x0:x1], crop, mask[y0:y1, x0:x1], params), crop, (x0, y0)


def suction_points(
    depth_mm: NDArray[np.generic],
    intrinsics: Intrinsics,
    mask: NDArray[np.bool_],
    T_world_cam: NDArray[np.float64],
    params: SuctionParams | None = None,
) -> list[SuctionPoint]:
    """The best suction points on the object under ``mask`` (H, W), best first (see the module's ranking); empty
    when no pixel passes the normal and curvature thresholds."""
    params = params or SuctionParams()
    T_world_cam = check_pose(T_world_cam, "T_world_cam")
    z, mask = _checked(depth_mm, intrinsics, mask, params)
    if np.count_nonzero(mask & np.isfinite(z)) < MIN_WINDOW_PX**2:
        return []
    maps, intrinsics, (x0, y0) = _cropped_maps(z, intrinsics, mask, params)
    R = T_world_cam[:3, :3]
    up_cam = R.T @ WORLD_UP
    with np.errstate(invalid="ignore"):
        cos_tilt = maps.normals_cam @ up_cam
        candidates = (
            maps.valid
            & (cos_tilt >= math.cos(math.radians(params.max_tilt_deg)))
            & (maps.curvature < params.max_curvature)
        )
    ys, xs = np.nonzero(candidates)
    if len(xs) == 0:
        return []
    # the point on the window's plane where the pixel's ray meets it: smoother than the pixel's own depth
    normals = maps.normals_cam[ys, xs]
    rays = pixel_rays(xs + 0.5, ys + 0.5, intrinsics)
    t = np.einsum("ij,ij->i", maps.centres_cam[ys, xs], normals) / np.einsum("ij,ij->i", rays, normals)
    points = rays * t[:, None]
    # the candidates' centroid: over a box's top face or a cylinder's top strip (symmetric about its top line,
    # where the visible object as a whole leans toward the camera)
    centroid = points.mean(axis=0)
    curvature = maps.curvature[ys, xs]
    edge = maps.edge_mm[ys, xs]
    centre_mm = np.linalg.norm(points - centroid, axis=1)
    tilt_deg = np.degrees(np.arccos(np.clip(cos_tilt[ys, xs], -1.0, 1.0)))
    level = np.clip(1.0 - tilt_deg / params.max_tilt_deg, 0.0, 1.0)
    score = (
        (1.0 - curvature / params.max_curvature)
        * np.minimum(1.0, edge / params.edge_full_mm)
        / (1.0 + centre_mm / params.centre_scale_mm)
        * level**4
    )
    alive = np.ones(len(score), bool)
    taken: list[int] = []
    while len(taken) < params.top_k and alive.any():
        i = int(np.flatnonzero(alive)[np.argmax(score[alive])])
        taken.append(i)
        alive &= (xs - xs[i]) ** 2 + (ys - ys[i]) ** 2 >= maps.window_px**2
    out = []
    for i in taken:
        n_world = R @ normals[i]
        x_world = WORLD_UP if abs(float(n_world[0])) > 0.999 else np.array([1.0, 0.0, 0.0])
        x_world = x_world - (x_world @ n_world) * n_world
        x_world /= np.linalg.norm(x_world)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2] = x_world, np.cross(n_world, x_world), n_world
        T[:3, 3] = T_world_cam[:3, :3] @ points[i] + T_world_cam[:3, 3]
        tilt = math.degrees(math.acos(min(1.0, max(-1.0, float(cos_tilt[ys[i], xs[i]])))))
        out.append(
            SuctionPoint(
                (int(xs[i]) + x0, int(ys[i]) + y0),
                T,
                n_world,
                float(curvature[i]),
                float(edge[i]),
                tilt,
                float(score[i]),
            )
        )
    return out


def surface_axis(
    depth_mm: NDArray[np.generic],
    intrinsics: Intrinsics,
    mask: NDArray[np.bool_],
    T_world_cam: NDArray[np.float64],
    point: SuctionPoint,
    params: SuctionParams | None = None,
    radius_mm: float = AXIS_RADIUS_MM,
) -> NDArray[np.float64] | None:
    """The direction (unit, world) along which the surface under ``mask`` does not curve around ``point``: a lying
    cylinder's axis, found as the direction no normal within ``radius_mm`` of the point leans along (the smallest
    eigenvector of the normals' second moment; normals more than ``AXIS_MAX_TURN_DEG`` from the point's, an end
    cap's, are left out). None where the normals there hardly turn (a flat face: every direction is as good) or
    too few have a normal.

    Why it matters: a cup holds a cylinder along a line, and a held cylinder turned about an axis parallel to that
    line rolls off the lip, where turned about one across it the whole line bears the load."""
    params = params or SuctionParams()
    T_world_cam = check_pose(T_world_cam, "T_world_cam")
    z, mask = _checked(depth_mm, intrinsics, mask, params)
    if np.count_nonzero(mask & np.isfinite(z)) < MIN_WINDOW_PX**2:
        return None
    maps, _, _ = _cropped_maps(z, intrinsics, mask, params)
    R = T_world_cam[:3, :3]
    at_cam = R.T @ (point.T_world_point[:3, 3] - T_world_cam[:3, 3])
    n0_cam = R.T @ point.normal
    normals = maps.normals_cam[maps.valid]
    centres = maps.centres_cam[maps.valid]
    near = (np.linalg.norm(centres - at_cam, axis=1) <= radius_mm) & (
        normals @ n0_cam >= math.cos(math.radians(AXIS_MAX_TURN_DEG))
    )
    if np.count_nonzero(near) < MIN_WINDOW_PX**2:
        return None
    moment = np.einsum("ni,nj->ij", normals[near], normals[near]) / np.count_nonzero(near)
    values, vectors = np.linalg.eigh(moment)  # ascending
    if values[1] < AXIS_MIN_SPREAD * float(np.trace(moment)):
        return None
    axis = R @ vectors[:, 0]
    return np.asarray(axis / np.linalg.norm(axis), np.float64)


def _default_suction_tcp() -> NDArray[np.float64]:
    return translation((0.0, 0.0, 170.0))


@dataclass(frozen=True)
class SuctionTool:
    """A suction cup on a shaft (mm): the TCP at the cup's lip centre, z along the approach; the cup
    ``cup_radius_mm`` × ``cup_length_mm`` behind it, then the shaft. ``T_flange_tcp``: the TCP offset."""

    cup_radius_mm: float = 10.0
    cup_length_mm: float = 20.0
    shaft_radius_mm: float = 8.0
    shaft_length_mm: float = 150.0
    T_flange_tcp: NDArray[np.float64] = field(default_factory=_default_suction_tcp)

    def parts(self) -> tuple[ToolPart, ...]:
        """The cup and the shaft, TCP frame."""
        cup_z = -self.cup_length_mm / 2
        shaft_z = -self.cup_length_mm - self.shaft_length_mm / 2
        return (
            CylinderPart("suction cup", translation((0.0, 0.0, cup_z)), self.cup_radius_mm, self.cup_length_mm),
            CylinderPart("suction shaft", translation((0.0, 0.0, shaft_z)), self.shaft_radius_mm, self.shaft_length_mm),
        )


@dataclass(frozen=True, eq=False)
class SuctionPoses:
    """The cup's TCP at the point (pressed ``press_mm`` in), ``pre_mm`` back along the normal, ``lift_mm`` up."""

    T_world_pre_tcp: NDArray[np.float64]
    T_world_tcp: NDArray[np.float64]
    T_world_lift_tcp: NDArray[np.float64]

    def turned(self, deg: float) -> SuctionPoses:
        """The same poses turned ``deg`` about the cup's axis: the same pick for a round cup, another wrist."""
        c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
        R = np.eye(4)
        R[:2, :2] = ((c, -s), (s, c))
        return SuctionPoses(self.T_world_pre_tcp @ R, self.T_world_tcp @ R, self.T_world_lift_tcp @ R)


def suction_poses(
    point: SuctionPoint,
    pre_mm: float = PRE_GRASP_MM,
    lift_mm: float = 150.0,
    press_mm: float = 0.0,
    *,
    from_above: bool = False,
) -> SuctionPoses:
    """TCP poses for a suction pick: z against the normal (into the surface), x along the point's -x so the frame
    stays right-handed. The pre-suction pose lies ``pre_mm`` back along the normal, or, ``from_above``, as far
    straight above the point (world z) with the cup already along the normal: a face that leans toward a tote wall
    has its normal's line pass through the wall, and the straight line down from above keeps the lip parallel to
    the face all the way, so it meets the face all round at once just the same."""
    T = point.T_world_point @ np.diag([-1.0, 1.0, -1.0, 1.0])  # 180° about y: z into the surface
    at = T @ translation((0.0, 0.0, press_mm))
    pre = (
        translation(WORLD_UP * (pre_mm + press_mm)) @ at
        if from_above
        else at @ translation((0.0, 0.0, -pre_mm - press_mm))
    )
    return SuctionPoses(pre, at, translation(WORLD_UP * lift_mm) @ at)
