"""BOP, as its format description (bop_toolkit ``docs/bop_datasets_format.md``) lays it out.

``<split>/<scene_id:06d>/{rgb,depth,mask,mask_visib}/<im_id:06d>[_<gt_id:06d>].png`` with ``scene_camera.json``,
``scene_gt.json`` and ``scene_gt_info.json`` per scene, ``camera.json`` at the root and ``models/obj_<id:06d>.ply``
(ASCII, mm, with vertex normals) and ``models/models_info.json`` per product. Scene ids are the database's scene
ids, image ids the view's index, object ids the product's database id (from 1, stable like the category ids).

``mask/`` is the object's whole silhouette (its box or cylinder model in the ground-truth pose; both are convex, so
the silhouette is the convex hull of the projected vertices), ``mask_visib/`` the object label's pixels; the info
counts come from the same masks, ``px_count_all`` and ``bbox_obj`` over the truncated part too (BOP renders on an
enlarged canvas). Only objects with a pose (``T_world_cam`` and ``T_world_obj`` known) and a model are ground truth.

Pixel conventions: our intrinsics put pixel edges at integers (the renderer's, and our polygons'); BOP's ``cam_K``
is OpenCV's, pixel centres at integers, so its principal point is ours minus half a pixel. Depth PNGs are ``uint16``
mm (``depth_scale`` 1.0).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from labeling.formats.model import ExportView
from labeling.masks import Mask, mask_rle, polygon_mask, rle_bbox

CYLINDER_SEGMENTS = 72  # the renderer's cylinder (synth/meshes.py)
HALF_PIXEL = 0.5
Array = NDArray[np.float64]


@dataclass(frozen=True)
class ProductModel:
    """A product's shape (``box``: ``width`` × ``depth`` × ``height`` along x, y, z; ``cylinder``: ``radius`` and
    ``height`` along z), mm, origin at the centre: the product frame of ``T_world_obj``."""

    shape: str
    size_mm: Mapping[str, float]


def _box_mesh(w: float, d: float, h: float) -> tuple[Array, Array, NDArray[np.int64]]:
    x, y, z = w / 2, d / 2, h / 2
    # each face: its outward normal and its corners counter-clockwise seen from outside
    faces = [
        ((0, -1, 0), [(-x, -y, -z), (x, -y, -z), (x, -y, z), (-x, -y, z)]),
        ((0, 1, 0), [(x, y, -z), (-x, y, -z), (-x, y, z), (x, y, z)]),
        ((-1, 0, 0), [(-x, y, -z), (-x, -y, -z), (-x, -y, z), (-x, y, z)]),
        ((1, 0, 0), [(x, -y, -z), (x, y, -z), (x, y, z), (x, -y, z)]),
        ((0, 0, 1), [(-x, -y, z), (x, -y, z), (x, y, z), (-x, y, z)]),
        ((0, 0, -1), [(-x, y, -z), (x, y, -z), (x, -y, -z), (-x, -y, -z)]),
    ]
    vertices: list[tuple[float, float, float]] = []
    normals: list[tuple[int, int, int]] = []
    tris: list[tuple[int, int, int]] = []
    for normal, corners in faces:
        base = len(vertices)
        vertices += corners
        normals += [normal] * 4
        tris += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(vertices, float), np.array(normals, float), np.array(tris, np.int64)


def _cylinder_mesh(r: float, h: float, n: int = CYLINDER_SEGMENTS) -> tuple[Array, Array, NDArray[np.int64]]:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    radial = np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=1)
    side = np.concatenate([np.c_[ring, np.full(n, -h / 2)], np.c_[ring, np.full(n, h / 2)]])
    cap_top = np.concatenate([[[0.0, 0.0, h / 2]], np.c_[ring, np.full(n, h / 2)]])
    cap_bottom = np.concatenate([[[0.0, 0.0, -h / 2]], np.c_[ring, np.full(n, -h / 2)]])
    vertices = np.concatenate([side, cap_top, cap_bottom])
    up, down = np.tile([0.0, 0.0, 1.0], (n + 1, 1)), np.tile([0.0, 0.0, -1.0], (n + 1, 1))
    normals = np.concatenate([radial, radial, up, down])
    tris: list[tuple[int, int, int]] = []
    for i in range(n):
        j = (i + 1) % n
        tris += [(i, j, n + j), (i, n + j, n + i)]  # side, outward
    top, bottom = 2 * n, 3 * n + 1
    tris += [(top, top + 1 + i, top + 1 + (i + 1) % n) for i in range(n)]
    tris += [(bottom, bottom + 1 + (i + 1) % n, bottom + 1 + i) for i in range(n)]
    return vertices.astype(float), normals.astype(float), np.array(tris, np.int64)


def model_mesh(model: ProductModel) -> tuple[Array, Array, NDArray[np.int64]]:
    """Vertices (mm), unit vertex normals and triangles (counter-clockwise seen from outside) of ``model``."""
    size = model.size_mm
    if model.shape == "box":
        return _box_mesh(float(size["width"]), float(size["depth"]), float(size["height"]))
    if model.shape == "cylinder":
        return _cylinder_mesh(float(size["radius"]), float(size["height"]))
    raise ValueError(f"shape: must be box or cylinder, got {model.shape!r}")


def model_ply(model: ProductModel) -> bytes:
    """``model`` as an ASCII PLY (mm) with vertex normals, as BOP's models are."""
    vertices, normals, tris = model_mesh(model)
    head = [
        "ply",
        "format ascii 1.0",
        "comment textpnp product model, mm",
        f"element vertex {len(vertices)}",
        *(f"property float {p}" for p in ("x", "y", "z", "nx", "ny", "nz")),
        f"element face {len(tris)}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    rows = [" ".join(f"{v:.6g}" for v in (*p, *n)) for p, n in zip(vertices, normals, strict=True)]
    rows += [f"3 {a} {b} {c}" for a, b, c in tris]
    return ("\n".join(head + rows) + "\n").encode()


def model_info(model: ProductModel) -> dict[str, float]:
    """BOP's ``models_info`` entry (mm): the diameter (largest distance between two vertices) and the 3D box."""
    vertices, _, _ = model_mesh(model)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    if model.shape == "box":
        diameter = float(np.linalg.norm(hi - lo))
    else:  # two rim points opposite each other on opposite caps
        diameter = float(np.hypot(2 * float(model.size_mm["radius"]), float(model.size_mm["height"])))
    info = {"diameter": diameter}
    for axis, (a, b) in zip("xyz", zip(lo, hi, strict=True), strict=True):
        info[f"min_{axis}"] = float(a)
        info[f"size_{axis}"] = float(b - a)
    return info


def bop_cam_k(view: ExportView) -> list[float]:
    """``cam_K`` row-wise in OpenCV's convention (pixel centres at integers): our principal point − 0.5 px."""
    return [view.fx, 0.0, view.cx - HALF_PIXEL, 0.0, view.fy, view.cy - HALF_PIXEL, 0.0, 0.0, 1.0]


def camera_json(view: ExportView) -> bytes:
    """The dataset's ``camera.json`` (BOP: for sensor simulation; per-image ``cam_K`` is in ``scene_camera``)."""
    K = bop_cam_k(view)
    doc = {"cx": K[2], "cy": K[5], "depth_scale": 1.0, "fx": K[0], "fy": K[4], "height": view.height}
    return json.dumps({**doc, "width": view.width}, indent=1).encode()


def _inverse(T: Array) -> Array:
    inv = np.eye(4)
    inv[:3, :3] = T[:3, :3].T
    inv[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inv


def silhouette(model: ProductModel, T_m2c: Array, view: ExportView, offset: tuple[int, int] = (0, 0)) -> Mask | None:
    """The model's whole silhouette in ``T_m2c`` (mm) on a canvas grown by ``offset`` (x, y) px on every side, in
    our pixel convention; None when part of the model lies behind the camera."""
    vertices, _, _ = model_mesh(model)
    cam = vertices @ T_m2c[:3, :3].T + T_m2c[:3, 3]
    if (cam[:, 2] <= 1e-6).any():
        return None
    u = view.fx * cam[:, 0] / cam[:, 2] + view.cx + offset[0]
    v = view.fy * cam[:, 1] / cam[:, 2] + view.cy + offset[1]
    hull = _convex_hull(np.stack([u, v], axis=1))
    return polygon_mask(
        [[(float(x), float(y)) for x, y in hull]], view.width + 2 * offset[0], view.height + 2 * offset[1]
    )


def _convex_hull(points: Array) -> Array:
    """Andrew's monotone chain: the hull's vertices, counter-clockwise."""
    pts = sorted(set(map(tuple, points.tolist())))
    if len(pts) < 3:
        return np.array(pts, float)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while (
                len(out) >= 2
                and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1]) - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0]))
                <= 0
            ):
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], float)


def _bbox(mask: Mask, offset: tuple[int, int] = (0, 0)) -> list[int]:
    if not mask.any():
        return [-1, -1, -1, -1]
    x, y, w, h = (round(v) for v in rle_bbox(mask_rle(mask)))
    return [x - offset[0], y - offset[1], w, h]


@dataclass
class BopView:
    """One view's BOP records: its ``scene_camera`` entry, ground truth, info and masks (per ground truth)."""

    camera: dict[str, Any]
    gt: list[dict[str, Any]] = field(default_factory=list)
    info: list[dict[str, Any]] = field(default_factory=list)
    masks: list[tuple[Mask, Mask]] = field(default_factory=list)  # (silhouette, visible) per ground truth
    without_pose: int = 0


def bop_view(
    view: ExportView,
    models: Mapping[str, ProductModel],
    obj_ids: Mapping[str, int],
    depth_mm: NDArray[np.uint16] | None,
) -> BopView:
    """The BOP records of ``view``; ``models`` and ``obj_ids`` are keyed by product slug. Objects without a pose or
    a model are counted in ``without_pose``, not written (BOP ground truth is a pose)."""
    camera: dict[str, Any] = {"cam_K": bop_cam_k(view), "depth_scale": 1.0}
    T_cam_world = _inverse(np.asarray(view.T_world_cam, float)) if view.T_world_cam else None
    if T_cam_world is not None:
        camera["cam_R_w2c"] = T_cam_world[:3, :3].reshape(-1).tolist()
        camera["cam_t_w2c"] = T_cam_world[:3, 3].tolist()
    out = BopView(camera)
    pad = (view.width, view.height)  # BOP's enlarged canvas: the image size again on every side
    for obj in view.objects:
        model = models.get(obj.product)
        if T_cam_world is None or obj.T_world_obj is None or model is None or obj.product not in obj_ids:
            out.without_pose += 1
            continue
        T_m2c = T_cam_world @ np.asarray(obj.T_world_obj, float)
        large = silhouette(model, T_m2c, view, pad)
        if large is None:
            out.without_pose += 1
            continue
        whole = large[view.height : 2 * view.height, view.width : 2 * view.width]
        label = next((lb for lb in view.labels if lb.kind == "object" and lb.instance == obj.instance), None)
        visible = (
            polygon_mask(label.parts, view.width, view.height)
            if label is not None
            else np.zeros((view.height, view.width), bool)
        )
        px_all, px_visib = int(large.sum()), int(visible.sum())
        valid = int((whole & (depth_mm > 0)).sum()) if depth_mm is not None else 0
        out.gt.append(
            {
                "obj_id": obj_ids[obj.product],
                "cam_R_m2c": T_m2c[:3, :3].reshape(-1).tolist(),
                "cam_t_m2c": T_m2c[:3, 3].tolist(),
            }
        )
        out.info.append(
            {
                "bbox_obj": _bbox(large, pad),
                "bbox_visib": _bbox(visible),
                "px_count_all": px_all,
                "px_count_valid": valid,
                "px_count_visib": px_visib,
                # the label's pixels over the silhouette's, at most 1 (a polygon may spill a pixel past the model)
                "visib_fract": min(1.0, px_visib / px_all) if px_all else 0.0,
            }
        )
        out.masks.append((whole, visible))
    return out


def scene_files(views: Mapping[int, BopView]) -> dict[str, bytes]:
    """``scene_camera.json``, ``scene_gt.json`` and ``scene_gt_info.json`` of one scene's views (by image id)."""
    order = sorted(views)
    return {
        "scene_camera.json": json.dumps({str(i): views[i].camera for i in order}, indent=1).encode(),
        "scene_gt.json": json.dumps({str(i): views[i].gt for i in order}, indent=1).encode(),
        "scene_gt_info.json": json.dumps({str(i): views[i].info for i in order}, indent=1).encode(),
    }


def models_files(models: Mapping[int, ProductModel]) -> dict[str, bytes]:
    """``models/obj_<id:06d>.ply`` and ``models/models_info.json`` for the objects (by object id)."""
    files = {f"models/obj_{i:06d}.ply": model_ply(m) for i, m in sorted(models.items())}
    info = {str(i): model_info(m) for i, m in sorted(models.items())}
    files["models/models_info.json"] = json.dumps(info, indent=1).encode()
    return files
