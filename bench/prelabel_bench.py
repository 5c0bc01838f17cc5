"""Object pre-labeller quality and speed on rendered scenes seen through an SR300-like depth camera, split by scene.

Two datasets are rendered through the synthetic generator, and every view's depth is passed through
``synth.depth_noise.sr300_depth`` (noise growing with depth², holes at depth edges and on dark or shiny surfaces)
before it is stored, so training, pre-labelling and the baseline all see camera-like depth. The light varies as
the generator makes it: a random hue (saturation up to 0.35) and intensity (2–5) per scene.

- **single**: 30 scenes × 10 views of one object each;
- **clutter**: 10 scenes each of 3, 5 and 7 objects (the paper's Clutter-3/5/7), 10 views each.

Each dataset is split by scene (``labeling.splits``, within each object count): a third of the scenes are **test
scenes**, none of whose views trains anything; the rest are the pool. The synthetic object labels of N random pool
views (50, then 20 for single; 50 for clutter) are kept and those of every other view deleted; an object FCN is
trained on them through the training service with its default training (``TrainRequest``'s default steps,
2000 for an object net: what ``textpnp prelabel train`` and ``POST /prelabel/train`` do unless told otherwise;
``--steps`` overrides it; the training's own held-out split is by scene too) and every unlabelled view is
pre-labelled through the run service (predict, polygon, store the drafts; the scene's object count is known to
the pre-labeller, as the catalog holds it). The drafts of the test views are scored against their synthetic
ground truth:

- single: mean pixel IoU of the view's object mask;
- clutter: **instance IoU**: per view, the drafts and the ground-truth instances are matched one to one (Hungarian,
  on IoU); each ground-truth instance scores its match's IoU, or 0 if unmatched; the mean over all instances.

The **label-free depth baseline** is scored on the same test views in the same run: from the stored (noisy) depth,
the intrinsics and ``T_world_cam``, the pixels whose point lies inside the tote's inner footprint (5 mm clear of
the walls) and more than 5 mm above its floor; single: their largest connected area; clutter: their connected
areas (8-connected, ≥ 0.2% of the view, as the FCN) as instances. A second line gives it with the camera's holes
closed (a 7 px morphological closing, inner holes filled). Its parameters were set before any run; the FCN's
post-processing constants were set on scenes of another seed, never on these test scenes.

Targets on a 2-core machine: single mean IoU ≥ 0.95 with 50 labelled views and above the baseline; clutter
instance IoU ≥ 0.85 with 50 labelled views. The default run takes about 10–15 minutes on a quiet machine (the
clutter part alone took 44 minutes at a load of 5 on the 2 cores).

    python bench/prelabel_bench.py [--views 10] [--steps N] [--single-scenes 30] [--clutter-scenes 10]
        [--single-labels 50,20] [--clutter-labels 50] [--seed 3]
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np
from demo_db import demo_db
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment  # type: ignore[import-untyped]  # scipy comes with pyrender
from sqlalchemy import select

from labeling.masks import iou, polygon_mask
from labeling.png import encode_png
from labeling.splits import split_by_scene
from labeling.vocabulary import LabelKind, LabelSource
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import DatasetKind
from server.db.models import Label, Scene, User, View
from server.schemas.datasets import DatasetCreate
from server.services.datasets import create_dataset
from server.services.labels import delete_label
from server.services.prelabel_data import decode_colour, decode_depth
from server.services.prelabel_run import prelabel_dataset
from server.services.prelabel_train import TrainRequest, train_model
from server.services.synthetic import load_catalog, write_scene
from synth.depth_noise import sr300_depth
from synth.generate import GenerateRequest, SceneRecord, render_scenes

Mask = NDArray[np.bool_]
Instances = dict[int, list[Mask]]  # view id → instance masks

TOTE_MM = GenerateRequest("", 1).tote_mm
TEST_FRACTION = 1 / 3
FLOOR_CLEARANCE_MM = 5.0  # "above the floor": more than this (≈ 3.5 σ of the depth noise at 650 mm)
WALL_MARGIN_MM = 5.0
MIN_AREA_FRACTION = 0.002  # as the FCN's instances
CLOSE_PX = 3  # the baseline with holes closed: a 7 px disc


@dataclass(frozen=True)
class Rendered:
    dataset_id: int
    groups: dict[int, list[int]]  # objects per scene → scene ids
    views: int
    seconds: float


def _noisy(record: SceneRecord, rng: np.random.Generator) -> SceneRecord:
    views = []
    for view in record.views:
        depth = decode_depth(view.depth_png)
        colour = decode_colour(view.colour_png)
        views.append(replace(view, depth_png=encode_png(sr300_depth(depth, colour, rng))))
    return replace(record, views=tuple(views))


def render(
    db: Database, blobs: BlobStore, user_id: int, name: str, groups: list[tuple[int, int]], views: int, seed: int
) -> Rendered:
    """Render ``groups`` of (objects, scenes) into dataset ``name``, each view's depth through the SR300 model."""
    start = time.perf_counter()
    with db.write_session() as session:
        catalog = load_catalog(session, blobs)
        dataset_id = create_dataset(session, DatasetCreate(name=name, kind=DatasetKind.virtual_train)).id
    scene_ids: dict[int, list[int]] = {}
    count = 0
    for k, (objects, scenes) in enumerate(groups):
        request = GenerateRequest(name, scenes, views, objects, augment=False, seed=seed + k, workers=2)
        # written in scene-number order, whatever order the workers finish in: the same ids every run, so the same
        # scene splits (here and in the training service)
        records = sorted(render_scenes(list(range(scenes)), request, catalog), key=lambda r: r.number)
        for record in records:
            noisy = _noisy(record, np.random.default_rng([seed, k, record.number, 7]))
            with db.write_session() as session:  # one short transaction a scene, as the generator writes
                user = session.get(User, user_id)
                assert user is not None
                named = replace(noisy, name=f"o{objects}-{record.number:03d}")
                count += write_scene(session, blobs, dataset_id, named, user)[0]
        with db.read_session() as session:
            scene_ids[objects] = sorted(
                session.scalars(
                    select(Scene.id).where(Scene.dataset_id == dataset_id, Scene.name.like(f"o{objects}-%"))
                )
            )
    return Rendered(dataset_id, scene_ids, count, time.perf_counter() - start)


def _instances(db: Database, view_ids: set[int], source: LabelSource) -> Instances:
    """Each object label of ``source`` on the views as one instance mask (a label is one instance)."""
    out: Instances = defaultdict(list)
    with db.read_session() as session:
        sizes = {v.id: (v.width, v.height) for v in session.scalars(select(View).where(View.id.in_(view_ids)))}
        for label in session.scalars(
            select(Label).where(Label.view_id.in_(view_ids), Label.kind == LabelKind.object, Label.source == source)
        ):
            out[label.view_id].append(polygon_mask(label.polygon, *sizes[label.view_id]))
    return out


def _drop_labels(db: Database, view_ids: set[int], user_id: int, source: LabelSource | None = None) -> None:
    with db.write_session() as session:
        user = session.get(User, user_id)
        assert user is not None
        stmt = select(Label.id).where(Label.view_id.in_(view_ids), Label.kind == LabelKind.object)
        if source is not None:
            stmt = stmt.where(Label.source == source)
        for label_id in list(session.scalars(stmt)):
            delete_label(session, label_id, user)


def _union(masks: list[Mask], shape: tuple[int, int]) -> Mask:
    out = np.zeros(shape, bool)
    for m in masks:
        out |= m
    return out


def matched_ious(truth: list[Mask], found: list[Mask]) -> list[float]:
    """Each ground-truth instance's IoU with its one-to-one match among ``found`` (the matching of largest total
    IoU: Hungarian), 0 when unmatched."""
    if not truth:
        return []
    if not found:
        return [0.0] * len(truth)
    scores = np.array([[iou(t, f) for f in found] for t in truth])
    rows, cols = linear_sum_assignment(-scores)
    out = [0.0] * len(truth)
    for r, c in zip(rows, cols, strict=True):
        out[int(r)] = float(scores[r, c])
    return out


def above_floor(
    depth_mm: NDArray[np.uint16], fx: float, fy: float, cx: float, cy: float, T_world_cam: NDArray[np.float64]
) -> Mask:
    """Pixels whose point (from depth, intrinsics and ``T_world_cam``) lies over the tote's inner footprint, clear
    of its walls, and more than ``FLOOR_CLEARANCE_MM`` above its floor (world z = 0); no depth is never above."""
    height, width = depth_mm.shape
    z = depth_mm.astype(np.float64)
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    cam = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], axis=-1)
    world = cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    length, width_mm, _ = TOTE_MM
    inside = (np.abs(world[..., 0]) < length / 2 - WALL_MARGIN_MM) & (
        np.abs(world[..., 1]) < width_mm / 2 - WALL_MARGIN_MM
    )
    return (z > 0) & inside & (world[..., 2] > FLOOR_CLEARANCE_MM)


def baseline_instances(mask: Mask, objects: int | None) -> list[Mask]:
    """Connected areas of ``mask`` of at least ``MIN_AREA_FRACTION`` of the view, largest first (``objects`` of
    them when given)."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    order = sorted(range(1, count), key=lambda c: -int(stats[c, cv2.CC_STAT_AREA]))
    keep = [c for c in order if stats[c, cv2.CC_STAT_AREA] >= MIN_AREA_FRACTION * mask.size]
    if objects is not None:
        keep = keep[:objects]
    return [labels == c for c in keep]


def closed(mask: Mask) -> Mask:
    """``mask`` closed morphologically (``CLOSE_PX``) and with its inner holes filled: the camera's holes gone."""
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * CLOSE_PX + 1, 2 * CLOSE_PX + 1))
    shut = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, kernel)
    flood = np.pad(shut, 1)  # a frame of background around it: the flood from a corner reaches all outside
    cv2.floodFill(flood, np.zeros((flood.shape[0] + 2, flood.shape[1] + 2), np.uint8), (0, 0), 2)
    return np.asarray(flood[1:-1, 1:-1] != 2)


def baseline(
    db: Database, blobs: BlobStore, view_ids: set[int], single: bool
) -> tuple[dict[int, list[Mask]], dict[int, list[Mask]]]:
    """The depth baseline's instances per view: as thresholded, and with the holes closed."""
    plain: dict[int, list[Mask]] = {}
    shut: dict[int, list[Mask]] = {}
    with db.read_session() as session:
        for v in session.scalars(select(View).where(View.id.in_(view_ids))):
            assert v.depth_blob is not None and v.T_world_cam is not None
            depth = decode_depth(blobs.get(v.depth_blob))
            mask = above_floor(depth, v.fx, v.fy, v.cx, v.cy, np.asarray(v.T_world_cam))
            plain[v.id] = baseline_instances(mask, 1 if single else None)
            shut[v.id] = baseline_instances(closed(mask), 1 if single else None)
    return plain, shut


@dataclass(frozen=True)
class Scores:
    mean: float
    low: float  # min over views (single) or instances (clutter)
    by_objects: dict[int, float]


def score(truth: Instances, found: dict[int, list[Mask]], test: dict[int, int], single: bool) -> Scores:
    """``test``: view id → objects in its scene."""
    per: dict[int, list[float]] = defaultdict(list)
    for view_id, objects in test.items():
        gt = truth.get(view_id, [])
        got = found.get(view_id, [])
        if single:
            shape = gt[0].shape
            per[objects].append(iou(_union(got, shape), _union(gt, shape)))
        else:
            per[objects].extend(matched_ious(gt, got))
    every = [s for v in per.values() for s in v]
    return Scores(float(np.mean(every)), float(np.min(every)), {k: float(np.mean(v)) for k, v in sorted(per.items())})


def experiment(
    db: Database,
    blobs: BlobStore,
    user_id: int,
    name: str,
    rendered: Rendered,
    labelled: list[int],
    steps: int | None,
    seed: int,
) -> None:
    single = set(rendered.groups) == {1}
    test_scenes: set[int] = set()
    pool_scenes: set[int] = set()
    for scenes in rendered.groups.values():
        split = split_by_scene(scenes, {"test": TEST_FRACTION, "pool": 1 - TEST_FRACTION}, seed)
        test_scenes |= split["test"]
        pool_scenes |= split["pool"]
    objects_of = {s: n for n, scenes in rendered.groups.items() for s in scenes}
    with db.read_session() as session:
        rows = session.execute(
            select(View.id, View.scene_id).join(Scene).where(Scene.dataset_id == rendered.dataset_id)
        ).all()
    test = {int(v): objects_of[int(s)] for v, s in rows if s in test_scenes}
    pool = sorted(int(v) for v, s in rows if s in pool_scenes)
    pool = [pool[i] for i in np.random.default_rng(seed).permutation(len(pool))]
    everything = set(test) | set(pool)
    truth = _instances(db, everything, LabelSource.synthetic)
    instances = sum(len(truth[v]) for v in test)
    print(
        f"{name} dataset: {len(everything)} views in {len(test_scenes) + len(pool_scenes)} scenes "
        f"({rendered.views / rendered.seconds:.1f} views/s rendered with SR300 depth); test: {len(test)} views "
        f"in {len(test_scenes)} scenes no model trains on, {instances} object instances"
    )
    what = "mean IoU" if single else "instance IoU"
    plain, shut = baseline(db, blobs, set(test), single)
    base = score(truth, plain, test, single)
    for label, result in (("depth baseline", base), ("depth baseline, holes closed", score(truth, shut, test, single))):
        by = "" if single else ", " + ", ".join(f"{k} objects {v:.4f}" for k, v in result.by_objects.items())
        print(f"{name} {what} {label}: {result.mean:.4f} (min {result.low:.3f}{by})")
    _drop_labels(db, set(test), user_id)
    for n in labelled:
        _drop_labels(db, set(pool[n:]), user_id)
        _drop_labels(db, everything, user_id, LabelSource.prelabel)
        trained = train_model(
            db, blobs, TrainRequest(dataset_id=rendered.dataset_id, steps=steps), user_id, lambda f, m: True
        )
        run = prelabel_dataset(db, blobs, rendered.dataset_id, trained["model_id"], user_id, lambda f, m: True)
        drafts = _instances(db, set(test), LabelSource.prelabel)
        fcn = score(truth, drafts, test, single)
        by = "" if single else ", " + ", ".join(f"{k} objects {v:.4f}" for k, v in fcn.by_objects.items())
        held = trained["heldout_iou"]
        print(
            f"{name} {what} FCN {n} labels: {fcn.mean:.4f} (min {fcn.low:.3f}{by}; training's held-out scenes "
            f"{'-' if held is None else f'{held:.4f}'}, trained on {trained['train_views']} views)"
        )
        print(f"{name} FCN minus depth baseline, {n} labels: {fcn.mean - base.mean:+.4f} IoU")
        done = TrainRequest(dataset_id=rendered.dataset_id, steps=steps).optimiser_steps
        print(f"{name} train time, {n} labels, {done} steps: {trained['train_seconds']:.1f} s")
        print(f"{name} prelabel views/s, {n} labels: {run['views_per_s']:.1f} views/s ({run['views']} views)")


def _counts(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--single-scenes", type=int, default=30)
    parser.add_argument("--clutter-scenes", type=int, default=10, help="scenes of each of 3, 5 and 7 objects")
    parser.add_argument("--views", type=int, default=10)
    parser.add_argument("--steps", type=int, default=None, help="training steps (default: the service's default)")
    parser.add_argument("--single-labels", default="50,20", help="labelled views per round, e.g. 50,20")
    parser.add_argument("--clutter-labels", default="50")
    parser.add_argument("--seed", type=int, default=3)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    print(f"cores: {os.cpu_count()}")
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        db, blobs, user_id = demo_db(Path(tmp), "prelabel")
        for name, groups, labels in (
            ("single", [(1, args.single_scenes)], _counts(args.single_labels)),
            ("clutter", [(n, args.clutter_scenes) for n in (3, 5, 7)], _counts(args.clutter_labels)),
        ):
            if not labels or not all(scenes for _, scenes in groups):
                continue
            rendered = render(db, blobs, user_id, name, groups, args.views, args.seed)
            experiment(db, blobs, user_id, name, rendered, labels, args.steps, args.seed)
        db.dispose()
    print(f"bench time: {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
