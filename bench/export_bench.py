"""Export and evaluation at the paper's scale.

1. COCO export of a catalog the size of the real training set (28,498 views with images, 42,760 polygons) by
   ``textpnp export coco`` in its own process: wall time and peak memory (targets ≤ 20 s, ≤ 600 MB).
2. Table II evaluation (``evaluate_segmentation``: labels from the database, a COCO results file, matching,
   rotated rectangles) of a 2,000-view benchmark over the six subsets (target ≤ 2 s).

    python bench/export_bench.py [--scenes 920] [--eval-views 2000]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import random
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from catalog_seed import PAPER, colour_png, seed

from labeling.formats.model import categories_for
from labeling.masks import polygon_rle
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


def bench_export(tmp: Path, scenes: int) -> None:
    url = f"sqlite:///{tmp}/export.db"
    migrate.upgrade(url)
    db = Database(url)
    start = time.perf_counter()
    seed(db, BlobStore(tmp / "blobs"), scenes, status=LabelStatus.accepted)
    db.dispose()
    print(f"seeding time: {time.perf_counter() - start:.1f} s")
    env = {
        **os.environ,
        "TEXTPNP_DATABASE_URL": url,
        "TEXTPNP_BLOB_DIR": str(tmp / "blobs"),
        "TEXTPNP_DATA_DIR": str(tmp),
    }
    textpnp = Path(sys.executable).with_name("textpnp")
    out = tmp / "coco.zip"
    start = time.perf_counter()
    done = subprocess.run(
        [str(textpnp), "export", "coco", "--dataset", "real-train", "--out", str(out)],
        env=env,
        capture_output=True,
        text=True,
    )
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(done.stderr)
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    logging.info(done.stdout.strip())
    print(f"coco export views: {done.stdout.split(': ')[1].split(' view')[0]} views")
    print(f"coco export polygons: {done.stdout.split(', ')[1].split(' label')[0]} polygons")
    print(f"coco export time: {elapsed:.1f} s")
    print(f"coco export peak memory: {peak_mb:.0f} MB")
    print(f"coco export size: {out.stat().st_size / 1e6:.1f} MB")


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
        categories = {c.name: c.id for c in categories_for([p.slug for p in products])}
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
            rows = evaluate_segmentation(session, dataset.id, pred)
            elapsed = time.perf_counter() - start
        if name == "polygon":
            print(f"table2 visible brand names: {rows[-1].visible} brandnames")
        print(f"table2 evaluation time, {name} predictions: {elapsed:.2f} s")
    db.dispose()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=PAPER["scenes"])
    parser.add_argument("--eval-views", type=int, default=2000)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    print(f"cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        bench_table2(Path(tmp), args.eval_views)
        bench_export(Path(tmp), args.scenes)


if __name__ == "__main__":
    main()
