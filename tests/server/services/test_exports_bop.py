"""The BOP export of rendered clutter, read by a loader written from BOP's format description
(bop_toolkit ``docs/bop_datasets_format.md``; bop_toolkit itself is not on the package index) and a mesh library."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh
from PIL import Image
from shapely.geometry import MultiPoint

from labeling.masks import polygon_mask
from server.blobs import BlobStore
from server.db.engine import Database
from server.services.exports import ExportRequest, collect_views, run_export
from tests.synthetic import Rendered, render, write_dataset

SPLIT_FOLDER = "[0-9]" * 6


@pytest.fixture(scope="module")
def clutter(tmp_path_factory: pytest.TempPathFactory) -> Rendered:
    """3 scenes × 2 views of 4 demo products each: objects hide each other."""
    return render(tmp_path_factory.mktemp("bop-clutter"), scenes=3, views=2, objects=4, seed=5)


@dataclass
class BopImage:
    rgb: np.ndarray[Any, Any]
    depth_mm: np.ndarray[Any, Any]
    K: np.ndarray[Any, Any]
    gt: list[dict[str, Any]]
    info: list[dict[str, Any]]
    masks: list[np.ndarray[Any, Any]]
    masks_visib: list[np.ndarray[Any, Any]]


def load_split(root: Path, split: str) -> dict[tuple[int, int], BopImage]:
    """Every image of ``split`` as the format description lays it out, checking each file is where it says."""
    out: dict[tuple[int, int], BopImage] = {}
    for scene in sorted((root / split).glob(SPLIT_FOLDER)):
        camera = json.loads((scene / "scene_camera.json").read_text())
        gt = json.loads((scene / "scene_gt.json").read_text())
        info = json.loads((scene / "scene_gt_info.json").read_text())
        assert set(camera) == set(gt) == set(info)
        for key in camera:
            im_id = int(key)
            depth = np.asarray(Image.open(scene / "depth" / f"{im_id:06d}.png")).astype(np.float64)
            masks, visib = [], []
            for gt_id in range(len(gt[key])):
                name = f"{im_id:06d}_{gt_id:06d}.png"
                masks.append(np.asarray(Image.open(scene / "mask" / name)) > 0)
                visib.append(np.asarray(Image.open(scene / "mask_visib" / name)) > 0)
            out[(int(scene.name), im_id)] = BopImage(
                np.asarray(Image.open(scene / "rgb" / f"{im_id:06d}.png")),
                depth * camera[key]["depth_scale"],
                np.asarray(camera[key]["cam_K"], dtype=np.float64).reshape(3, 3),
                gt[key],
                info[key],
                masks,
                visib,
            )
    return out


def _hull(points: np.ndarray[Any, Any]) -> list[tuple[float, float]]:
    hull = MultiPoint([tuple(p) for p in points]).convex_hull
    return [(float(x), float(y)) for x, y in list(hull.exterior.coords)[:-1]]


def _bbox(mask: np.ndarray[Any, Any]) -> list[int]:
    ys, xs = np.nonzero(mask)
    return [int(xs.min()), int(ys.min()), int(xs.max() - xs.min() + 1), int(ys.max() - ys.min() + 1)]


def test_bop_export_loads_and_its_counts_match_the_masks(
    database: Database, blobs: BlobStore, clutter: Rendered, tmp_path: Path
) -> None:
    dataset_id = write_dataset(database, blobs, clutter, "clutter")
    request = ExportRequest("bop", dataset_id, statuses=(), split="train=0.67,test=0.33")
    with database.read_session() as session:
        manifest: dict[str, Any] = run_export(session, blobs, request, tmp_path / "bop")
        views = {(v.scene_id, v.index): v for v in collect_views(session, request)[0]}
    root = tmp_path / "bop"
    camera = json.loads((root / "camera.json").read_text())
    assert {"fx", "fy", "cx", "cy", "depth_scale", "width", "height"} <= set(camera)
    models_info = {int(k): v for k, v in json.loads((root / "models" / "models_info.json").read_text()).items()}
    meshes = {}
    for obj_id, model in models_info.items():
        # merged (BOP models repeat vertices along sharp edges for their normals): closed and facing outwards
        mesh = trimesh.load(root / "models" / f"obj_{obj_id:06d}.ply", process=False)
        assert isinstance(mesh, trimesh.Trimesh)
        assert len(mesh.vertex_normals) == len(mesh.vertices)
        mesh.merge_vertices(merge_norm=True)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
        extent = mesh.vertices.max(axis=0) - mesh.vertices.min(axis=0)
        assert [model["size_x"], model["size_y"], model["size_z"]] == pytest.approx(extent.tolist())
        assert model["min_x"] == pytest.approx(float(mesh.vertices[:, 0].min()))
        pairwise = np.linalg.norm(mesh.vertices[:, None] - mesh.vertices[None], axis=2).max()
        assert model["diameter"] == pytest.approx(float(pairwise), rel=1e-3)
        meshes[obj_id] = mesh
    recorded: list[tuple[float, float]] = []
    loaded = 0
    for split, count in manifest["splits"].items():
        images = load_split(root, split)
        assert len(images) == count
        for (scene_id, im_id), image in images.items():
            view = views[(scene_id, im_id)]
            assert image.rgb.shape[:2] == image.depth_mm.shape == (view.height, view.width)
            assert len(image.gt) == len(view.objects)  # every rendered object has a pose
            records = zip(view.objects, image.gt, image.info, image.masks, image.masks_visib, strict=True)
            for obj, gt, info, mask, visib in records:
                assert gt["obj_id"] in meshes
                # the fields BOP's scene_gt_info holds, computed from the very masks beside them
                assert info["px_count_visib"] == int(visib.sum()) > 0
                assert info["bbox_visib"] == _bbox(visib)
                assert info["px_count_all"] >= int(mask.sum()) > 0
                assert info["px_count_valid"] == int((mask & (image.depth_mm > 0)).sum())
                assert info["visib_fract"] == pytest.approx(min(1.0, info["px_count_visib"] / info["px_count_all"]))
                if info["px_count_all"] == mask.sum():  # not cut by the border: the box is the mask's
                    assert info["bbox_obj"] == _bbox(mask)
                # the model in the pose, projected with cam_K (OpenCV: pixel centres at integers), covers the
                # visible pixels: poses, intrinsics and models agree with the labels
                R = np.asarray(gt["cam_R_m2c"]).reshape(3, 3)
                cam = meshes[gt["obj_id"]].vertices @ R.T + np.asarray(gt["cam_t_m2c"])
                uv = (cam @ image.K.T)[:, :2] / cam[:, 2:3] + 0.5  # to our convention: pixel edges at integers
                silhouette = polygon_mask([_hull(uv)], view.width, view.height)
                assert (visib & silhouette).sum() >= 0.98 * visib.sum()
                label = next(lb for lb in view.labels if lb.kind == "object" and lb.instance == obj.instance)
                if label.visible_fraction is not None:
                    recorded.append((info["visib_fract"], label.visible_fraction))
                loaded += 1
    objects = sum(1 for v in views.values() for lb in v.labels if lb.kind == "object")
    assert loaded == objects > 0
    # BOP's visible fraction, from our model, pose and label, agrees with the renderer's own
    error = np.abs(np.array([a - b for a, b in recorded]))
    assert len(recorded) == loaded and error.max() <= 0.02
    assert manifest["bop"]["objects_without_pose"] == 0
