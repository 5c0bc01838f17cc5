"""Export and evaluation at the paper's scale.

1. COCO export of a catalog the size of the real training set (920 scenes: 28,498 views with images, 42,760
   polygons) by ``textpnp export coco`` in its own process: wall time, MB/s written, and the export process's own
   peak memory (``ru_maxrss`` from ``os.wait4`` on it). Every view has its own camera-like images, as the real set:
   a 640 × 480 colour PNG (≈ 440 KB) and a 16-bit depth PNG (≈ 175 KB), distinct per view (``ImagePool`` in
   ``catalog_seed``), ≈ 17.5 GB in all, and the zip holds them again: the bench needs about twice that free in
   the temporary folder and says so before seeding if it is not there (``--scenes`` makes a smaller catalog).
2. Table II evaluation (``evaluate_segmentation``: labels from the database, a COCO results file, matching,
   rotated rectangles) of a 2,000-view benchmark over the six subsets (target ≤ 2 s), and the rectangle fits alone,
   from the RLE runs (as Table II fits them) and, as the baseline, from decoded masks, in the same run.

    python bench/export_bench.py [--scenes 920] [--eval-views 2000] [--only table2|export]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pycocotools.mask as mask_utils
from catalog_seed import PAPER, VIEWS_PER_SCENE, ImagePool, colour_png, seed

from labeling.formats.model import categories_for
from labeling.geometry import RotatedRect, min_area_rect
from labeling.masks import polygon_rle, rle_mask
from labeling.rle_rects import rle_rects
from labeling.vocabulary import Environment, LabelKind, LabelStatus, ProductShape, Subset
from server.blobs import BlobStore
from server.db import migrate
from server.db.engine import Database
from server.db.enums import DatasetKind, Role
from server.schemas.datasets import DatasetCreate
from server.schemas.labels import LabelCreate
from server.schemas.products import ProductCreate
from server.schemas.scenes import SceneCreate
from server.schemas.users import UserCreate
from server.schemas.views import Intrinsics, ViewMeta
from server.services.datasets import create_dataset
from server.services.evaluation import evaluate_segmentation
from server.services.labels import add_label
from server.services.products import create_product
from server.services.scenes import create_scene
from server.services.users import create_user
from server.services.views import create_view

SUBSETS = list(Subset)


VIEW_BYTES = 615_000  # a pooled view's colour + depth PNGs


def _missing(scenes: int) -> int:
    """Views the hardware lost (the last 22 at the paper's size), as ``catalog_seed.seed`` makes them."""
    return scenes * VIEWS_PER_SCENE - min(round(PAPER["object"] * scenes / PAPER["scenes"]), scenes * VIEWS_PER_SCENE)


def bench_export(tmp: Path, scenes: int) -> None:
    views = scenes * VIEWS_PER_SCENE - _missing(scenes)
    need = 2 * views * VIEW_BYTES + 2 * 1024**3  # the blobs, the zip, room for the database and the rest
    free = shutil.disk_usage(tmp).free
    print(f"coco export catalog: {scenes} scenes, {views} views with images")
    if free < need:
        fits = int(scenes * (free - 2 * 1024**3) / (need - 2 * 1024**3))
        raise SystemExit(
            f"export bench: {need / 1e9:.1f} GB needed in {tmp}, {free / 1e9:.1f} GB free: "
            f"run with --scenes {max(fits, 1)} or free some space"
        )
    url = f"sqlite:///{tmp}/export.db"
    migrate.upgrade(url)
    db = Database(url)
    start = time.perf_counter()
    pool = ImagePool()
    blobs = BlobStore(tmp / "blobs")
    seed(db, blobs, scenes, status=LabelStatus.accepted, images=pool)
    db.dispose()
    print(f"seeding time: {time.perf_counter() - start:.1f} s")
    stored = sum(f.stat().st_size for f in (tmp / "blobs").rglob("*") if f.is_file())
    print(f"seeded image blobs: {stored / 1e9:.2f} GB")
    env = {
        **os.environ,
        "TEXTPNP_DATABASE_URL": url,
        "TEXTPNP_BLOB_DIR": str(tmp / "blobs"),
        "TEXTPNP_DATA_DIR": str(tmp),
    }
    textpnp = Path(sys.executable).with_name("textpnp")
    out = tmp / "coco.zip"
    stdout, stderr = tmp / "export.out", tmp / "export.err"
    with stdout.open("w") as out_file, stderr.open("w") as err_file:
        start = time.perf_counter()
        proc = subprocess.Popen(
            [str(textpnp), "export", "coco", "--dataset", "real-train", "--out", str(out)],
            env=env,
            stdout=out_file,
            stderr=err_file,
            text=True,
        )
        _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage: its peak resident memory
        elapsed = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(stderr.read_text())
    answer = stdout.read_text()
    peak_mb = usage.ru_maxrss / 1024  # KiB on Linux
    logging.info(answer.strip())
    size = out.stat().st_size
    print(f"coco export views: {answer.split(': ')[1].split(' view')[0]} views")
    print(f"coco export polygons: {answer.split(', ')[1].split(' label')[0]} polygons")
    print(f"coco export time: {elapsed:.1f} s")
    print(f"coco export throughput: {size / 1e6 / elapsed:.0f} MB/s")
    print(f"coco export peak memory: {peak_mb:.0f} MB")
    print(f"coco export size: {size / 1e6:.1f} MB")


def _quad(x: float, y: float, w: float, h: float) -> list[list[float]]:
    return [[x, y], [x + w, y + 1], [x + w, y + h], [x, y + h - 1]]


def bench_table2(tmp: Path, n_views: int) -> None:
    url = f"sqlite:///{tmp}/eval.db"
    migrate.upgrade(url)
    db = Database(url)
    rng = random.Random(2)
    colour = colour_png()
    intrinsics = Intrinsics(fx=615, fy=615, cx=320, cy=240)
    predictions: list[dict[str, Any]] = []
    with db.write_session() as session:
        user = create_user(session, UserCreate(name="bench", role=Role.admin, password="bench-password")).user
        products = [
            create_product(
                session,
                ProductCreate(
                    slug=f"p{i:02d}",
                    shape=ProductShape.box,
                    brand_text=f"P{i}",
                    size_mm={"width": 1, "depth": 1, "height": 1},
                ),
            )
            for i in range(20)
        ]
        categories = {c.name: c.id for c in categories_for([(p.id, p.slug) for p in products])}
        dataset = create_dataset(session, DatasetCreate(name="benchmark", kind=DatasetKind.benchmark))
        views_per_scene = 10
        for s in range(n_views // views_per_scene):
            scene = create_scene(
                session,
                SceneCreate(
                    dataset_id=dataset.id, name=f"s{s}", environment=Environment.real, subset=SUBSETS[s % len(SUBSETS)]
                ),
                commit=False,
            )
            for v in range(views_per_scene):
                view = create_view(
                    session,
                    BlobStore(tmp / "blobs"),
                    ViewMeta(scene_id=scene.id, index=v, intrinsics=intrinsics),
                    colour,
                    commit=False,
                )
                for k in range(rng.randint(1, 3)):
                    product = products[rng.randrange(20)]
                    x, y, w, h = 20 + 200 * k, rng.uniform(20, 380), rng.uniform(80, 160), rng.uniform(25, 60)
                    fields = LabelCreate(
                        view_id=view.id,
                        kind=LabelKind.brandname,
                        product_id=product.id,
                        polygon=[_quad(x, y, w, h)],
                        status=LabelStatus.accepted,
                    )
                    add_label(session, view, fields, user)
                    if rng.random() < 0.85:  # a prediction, a little off
                        dx, dy = rng.uniform(-8, 8), rng.uniform(-5, 5)
                        flat = [c for p in _quad(x + dx, y + dy, w * rng.uniform(0.9, 1.1), h) for c in p]
                        predictions.append(
                            {
                                "image_id": view.id,
                                "category_id": categories[f"brandname/{product.slug}"],
                                "segmentation": [flat],
                                "score": 0.9,
                            }
                        )
            session.commit()
    as_rle = [
        {
            **p,
            "segmentation": polygon_rle(
                [[(f[k], f[k + 1]) for k in range(0, len(f), 2)] for f in p["segmentation"]], 640, 480
            ),
        }
        for p in predictions
    ]
    print(f"table2 views: {n_views} views")
    for name, preds in (("polygon", predictions), ("RLE", as_rle)):
        pred = tmp / f"pred-{name}.json"
        pred.write_text(json.dumps(preds))
        with db.read_session() as session:
            evaluate_segmentation(session, dataset.id, pred)  # warm-up
            start = time.perf_counter()
            rows = evaluate_segmentation(session, dataset.id, pred).rows
            elapsed = time.perf_counter() - start
        if name == "polygon":
            print(f"table2 visible brand names: {rows[-1].visible} brandnames")
        print(f"table2 evaluation time, {name} predictions: {elapsed:.2f} s")
    db.dispose()
    _rect_fits([p["segmentation"] for p in as_rle])


def _decoded_rect(rle: dict[str, Any]) -> RotatedRect | None:
    """The baseline: the rectangle of the decoded mask's bounding-box crop (each column's top and bottom pixel)."""
    x, y, w, h = (int(v) for v in mask_utils.toBbox(rle))
    if w == 0 or h == 0:
        return None
    crop = rle_mask(rle)[y : y + h, x : x + w]
    cols = np.flatnonzero(crop.any(axis=0))
    top = crop[:, cols].argmax(axis=0)
    bottom = h - crop[::-1, cols].argmax(axis=0)
    xs = np.concatenate([cols, cols + 1, cols, cols + 1]) + x
    ys = np.concatenate([top, top, bottom, bottom]) + y
    return min_area_rect(np.stack([xs, ys], axis=1).astype(np.float64))


def _rect_fits(rles: list[dict[str, Any]]) -> None:
    """Table II's rectangle fits alone, from the runs (what it uses) and from decoded masks, in the same run."""
    start = time.perf_counter()
    from_runs = rle_rects(rles)
    runs_s = time.perf_counter() - start
    start = time.perf_counter()
    decoded = [_decoded_rect(r) for r in rles]
    decoded_s = time.perf_counter() - start
    assert all(
        a is not None and b is not None and abs(a.width - b.width) < 1e-9
        for a, b in zip(from_runs, decoded, strict=True)
    )
    print(f"table2 rectangle fits of {len(rles)} RLE masks: {runs_s:.2f} s from runs, {decoded_s:.2f} s decoded")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=PAPER["scenes"])
    parser.add_argument("--eval-views", type=int, default=2000)
    parser.add_argument("--only", choices=("table2", "export"), help="run one of the two benches")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    print(f"cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        if args.only != "export":
            bench_table2(Path(tmp), args.eval_views)
        if args.only != "table2":
            bench_export(Path(tmp), args.scenes)


if __name__ == "__main__":
    main()
