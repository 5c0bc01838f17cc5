"""Brand-name segmentation on the generated benchmark: Table II of the brand-name paper, through the real paths.

1. A virtual training set is rendered by the synthetic generator (``textpnp synth generate``): single-object
   scenes (the paper's batch training; Table I: 200 scenes × 54 views × 4 augmentations — ``--scenes 200 --views
   54 --augment``); with ``--multi-scenes N`` a second model learns from N multi-object scenes instead (5 products
   in the tote, duplicates allowed, 30% brand down, as many views each): the paper's open question, whether
   training on multi-object scenes lifts the clutter subsets.
2. The benchmark is built with another seed (``textpnp benchmark build``): the six subsets at ``--bench-scale`` of
   the paper's 290 scenes, one overhead view each, labels accepted. No scene is shared with the training set
   (different datasets, different seeds).
3. The brand-name model is trained through the training service (``textpnp prelabel train --kind brandname``:
   the factored model, views streamed from the blob store, no held-out split), the benchmark is pre-labelled
   through the maps service (``textpnp prelabel predict``) and scored by ``textpnp eval segmentation``'s own
   evaluation.

Printed, one figure a line: per subset ``f_score.<subset>``, ``ave_iou.<subset>`` (mean IoU of the brand names
with IoU ≥ 0.5), ``low_iou_pct.<subset>`` (share with IoU < 0.5), ``delta_theta_deg.<subset>``, ``visible.<subset>``
and ``scenes.<subset>``; then ``generate_s``, ``train_s``, ``total_train_s`` (set generated and model trained),
``peak_rss_gb`` (this process, which trains), ``inference_views_per_s`` (maps written, 4 rotations each). With
``--multi-scenes`` every figure of the second model follows with the prefix ``multi.``. The paper's Table II
(F-score 0.70 → 0.53 from Single-1 to Clutter-7) is not run here and is not printed as a baseline.

    python bench/brandname_bench.py [--scenes 200 (0: no single-object model)] [--views 54] [--augment]
        [--multi-scenes 0] [--steps N] [--bench-scale 1.0] [--seed 11] [--keep DIR]
"""

from __future__ import annotations

import argparse
import logging
import os
import resource
import shutil
import tempfile
import time
from pathlib import Path

from demo_db import dataset_id, demo_db, generate_set, quiet

from labeling.metrics.brandname import SubsetRow
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import ModelKind
from server.db.models import User
from server.services.benchmark import build_benchmark
from server.services.evaluation import evaluate_segmentation
from server.services.prelabel_run import brand_maps
from server.services.prelabel_train import DEFAULT_STEPS, TrainRequest, train_model
from synth.generate import GenerateRequest

log = logging.getLogger("brandname_bench")


def _print_rows(rows: list[SubsetRow], prefix: str) -> None:
    for r in rows:
        print(f"{prefix}scenes.{r.subset}: {r.scenes}")
        print(f"{prefix}visible.{r.subset}: {r.visible}")
        print(f"{prefix}f_score.{r.subset}: {r.f_score:.3f}")
        print(f"{prefix}ave_iou.{r.subset}: {'-' if r.mean_iou is None else f'{r.mean_iou:.3f}'}")
        print(f"{prefix}low_iou_pct.{r.subset}: {r.low_iou_pct:.1f}")
        dtheta = "-" if r.mean_dtheta_deg is None else f"{r.mean_dtheta_deg:.2f}"
        print(f"{prefix}delta_theta_deg.{r.subset}: {dtheta}")


def _train_and_score(
    db: Database, blobs: BlobStore, user_id: int, train_on: str, bench_id: int, steps: int, out: Path, prefix: str
) -> float:
    """Train on ``train_on``, pre-label the benchmark, print its figures; returns the training time (s)."""
    with db.read_session() as session:
        train_id = dataset_id(session, train_on)
    request = TrainRequest(train_id, ModelKind.brandname, steps=steps, holdout=0.0, name=f"bench {train_on}")
    start = time.perf_counter()
    trained = train_model(db, blobs, request, user_id, quiet)
    train_s = time.perf_counter() - start
    print(f"{prefix}train_s: {train_s:.0f}")
    print(f"{prefix}peak_rss_gb: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20:.2f}")
    maps = out / f"maps-{train_on}"
    start = time.perf_counter()
    done = brand_maps(db, blobs, bench_id, int(trained["model_id"]), maps, quiet)
    print(f"{prefix}inference_views_per_s: {done['views'] / (time.perf_counter() - start):.1f}")
    with db.read_session() as session:
        result = evaluate_segmentation(session, bench_id, maps)
    _print_rows(result.rows, prefix)
    return train_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=200, help="single-object training scenes (0: none)")
    parser.add_argument("--views", type=int, default=54, help="views per training scene")
    parser.add_argument("--augment", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--multi-scenes", type=int, default=0, help="multi-object scenes for a second model")
    parser.add_argument("--steps", type=int, default=DEFAULT_STEPS[ModelKind.brandname])
    parser.add_argument("--bench-scale", type=float, default=1.0)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--keep", type=Path, help="leave the database, blobs and models in this folder")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    folder = Path(tempfile.mkdtemp(prefix="brandname-bench-")) if args.keep is None else args.keep
    folder.mkdir(parents=True, exist_ok=True)
    print(f"cores: {os.cpu_count()}")
    try:
        db, blobs, user_id = demo_db(folder, "bench")
        start = time.perf_counter()
        with db.write_session() as session:
            user = session.get(User, user_id)
            assert user is not None
            build_benchmark(session, blobs, "benchmark", user, seed=args.seed + 1000, scale=args.bench_scale)
            bench_id = dataset_id(session, "benchmark")
        print(f"benchmark_build_s: {time.perf_counter() - start:.0f}")
        if args.scenes:  # --scenes 0: the multi-object model alone
            single = GenerateRequest(
                "virtual-single", args.scenes, args.views, 1, False, 0.0, args.augment, args.seed, args.workers
            )
            generate_s = generate_set(db, blobs, user_id, single)
            print(f"generate_s: {generate_s:.0f}")
            train_s = _train_and_score(db, blobs, user_id, "virtual-single", bench_id, args.steps, folder, "")
            print(f"total_train_s: {generate_s + train_s:.0f}")
        if args.multi_scenes:
            clutter = GenerateRequest(
                "virtual-multi", args.multi_scenes, args.views, 5, True, 0.3, args.augment, args.seed + 1, args.workers
            )
            generate_s = generate_set(db, blobs, user_id, clutter)
            print(f"multi.generate_s: {generate_s:.0f}")
            train_s = _train_and_score(db, blobs, user_id, "virtual-multi", bench_id, args.steps, folder, "multi.")
            print(f"multi.total_train_s: {generate_s + train_s:.0f}")
        db.dispose()
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
