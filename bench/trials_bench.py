"""The brand-name paper's end-to-end placement trials (Table III) on a generated benchmark, through the real paths.

1. The benchmark is built by the benchmark service (``textpnp benchmark build``): the six subsets at ``--scale`` of
   the paper's 290 scenes / 710 objects, stored object poses, labels accepted.
2. Both methods run through the trials service (``textpnp trials run``) in the simulated cell, ``--workers``
   processes: every scene cleared top-most first, every outcome read from the physics (hold monitors, the settled
   pose judged by the place rule), failed items retried at the end of each scene and counted apart.
3. Table III is read back from the catalog by the report service (``textpnp trials report``).

Perception is the scenes' ground truth (``--perception truth``, the default: grasping and placing measured apart
from perception) or the trained nets (``--perception fcn --model-from DIR --model-id N --object-model-id M``, a
folder ``bench/brandname_bench.py --keep DIR`` left, whose catalog the benchmark is then built into).

Printed, one figure a line: ``<stage>.<method>.<row>: rate [95% Wilson interval] (successes/trials)`` for every
cell of Table III (rows ``single-1``, ``duplicated-2``, ``multiple-2``, ``clutter-N.bn-up`` / ``.bn-down``;
``-`` where the method cannot try the row), then ``trials.<method>.per_s`` and ``trials.<method>.s``,
``benchmark.build_s`` and ``total_min``, and ``retry.<method>.placed`` (items a retry placed). The paper's
Table III is not run here and is not printed as a baseline. ``--pictures DIR`` writes the baseline-vs-active plot
and the key-frame strip of one active trial there (the README's pictures). ``--no-sleep`` runs the physics with every
body stepped every step (products at rest do not sleep): the baseline of the trials' speed, same seed.

    python bench/trials_bench.py [--scale 1.0] [--seed 0] [--workers N] [--methods baseline,active]
        [--perception truth|fcn --model-from DIR --model-id N --object-model-id M] [--keyframes] [--pictures DIR]
        [--no-sleep] [--keep DIR]
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import tempfile
import time
from pathlib import Path

from demo_db import demo_db

from robot.trial_record import Method, Stage
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Trial, User
from server.services.benchmark import build_benchmark
from server.services.trials_report import TrialsTable, trials_table
from server.services.trials_run import TrialsRequest, run_trials

log = logging.getLogger("trials_bench")

ROW_KEYS = {"Single-1": "single-1", "Duplicated-2": "duplicated-2", "Multiple-2": "multiple-2"}


def _row_key(label: str, subset: str, facing: str | None) -> str:
    return ROW_KEYS.get(label, f"{subset}.bn-{facing}" if facing else subset)


def print_table(table: TrialsTable) -> None:
    for row in table.rows:
        if row.group:
            continue
        key = _row_key(row.label, row.subset.value, row.brand_facing.value if row.brand_facing else None)
        for (method, stage), rate in row.cells.items():
            if rate is None:
                print(f"{stage.value}.{method.value}.{key}: -")
                continue
            low, high = rate.interval
            interval = f"[{low:.2f}, {high:.2f}]"
            print(f"{stage.value}.{method.value}.{key}: {rate.rate:.2f} {interval} ({rate.successes}/{rate.trials})")
    for retry in table.retries:
        if not retry.retried:
            continue
        where = retry.label.lower().replace(" ", ".")
        print(f"retry.{retry.method.value}.{where}: {retry.placed} of {retry.retried} placed")


def plot(table: TrialsTable, path: Path) -> None:
    """Baseline against active place success per row, with their 95% intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in table.rows if not r.group]
    labels = [r.label if r.brand_facing is None else f"{r.subset.value.title()}\n{r.label}" for r in rows]
    fig, ax = plt.subplots(figsize=(9, 3.6), dpi=110)
    for k, (method, colour) in enumerate(((Method.baseline, "#888888"), (Method.active, "#2b6cb0"))):
        xs, ys, lo, hi = [], [], [], []
        for i, row in enumerate(rows):
            rate = row.cells[(method, Stage.place)]
            if rate is None:
                continue
            low, high = rate.interval
            xs.append(i + (k - 0.5) * 0.36)
            ys.append(rate.rate)
            lo.append(max(0.0, rate.rate - low))  # the interval's ends can round past the rate at 0 and 1
            hi.append(max(0.0, high - rate.rate))
        ax.bar(xs, ys, width=0.34, color=colour, label=f"{method.value} place")
        ax.errorbar(xs, ys, yerr=[lo, hi], fmt="none", ecolor="black", capsize=2, linewidth=0.8)
    ax.set_xticks(range(len(rows)), labels, fontsize=7)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("place success")
    ax.set_title(
        f"Placement trials on '{table.benchmark}' ({table.perception} perception), 95% Wilson intervals", fontsize=9
    )
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def strip(db: Database, blobs: BlobStore, path: Path) -> None:
    """The key frames of the first placed active trial, side by side."""
    from PIL import Image
    from sqlalchemy import select

    from server.db.models import TrialRun

    with db.read_session() as session:
        trial = session.scalars(
            select(Trial)
            .join(TrialRun, TrialRun.id == Trial.run_id)
            .where(TrialRun.method == Method.active, Trial.succeeded.is_(True), Trial.retry.is_(False))
            .order_by(Trial.id)
        ).first()
        if trial is None or not trial.keyframes:
            log.warning("no placed active trial with key frames: no strip")
            return
        frames = [
            Image.open(blobs.path(trial.keyframes[m])).convert("RGB")
            for m in ("perceive", "grasp", "lift", "place")
            if m in trial.keyframes
        ]
    width, height = frames[0].size
    out = Image.new("RGB", (width * len(frames), height), "white")
    for k, frame in enumerate(frames):
        out.paste(frame, (k * width, 0))
    out.save(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scale", type=float, default=1.0, help="fraction of the paper's 290 scenes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--methods", default="baseline,active")
    parser.add_argument("--perception", choices=("truth", "fcn"), default="truth")
    parser.add_argument("--model-from", type=Path, help="a folder bench/brandname_bench.py --keep left (fcn)")
    parser.add_argument("--model-id", type=int, help="the brand-name model's id there")
    parser.add_argument("--object-model-id", type=int, help="the object model's id there (fcn, active)")
    parser.add_argument("--keyframes", action="store_true", help="render every trial's key frames (slower)")
    parser.add_argument(
        "--no-sleep", action="store_true", help="every body stepped every step (the physics before sleeping bodies)"
    )
    parser.add_argument("--pictures", type=Path, help="write the plot and a key-frame strip here")
    parser.add_argument("--keep", type=Path, help="keep the catalog (database and blobs) in this new folder")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    methods = [Method(m) for m in args.methods.split(",")]
    print(f"cores: {os.cpu_count()} (load average {os.getloadavg()[0]:.1f})")
    if args.keep is not None:
        args.keep.mkdir(parents=True)
    folder = args.keep or Path(tempfile.mkdtemp(prefix="trials-bench-"))
    started = time.perf_counter()
    try:
        if args.model_from is not None:
            db = Database(f"sqlite:///{args.model_from / 'bench.db'}")
            blobs = BlobStore(args.model_from / "blobs")
            with db.read_session() as session:
                user = session.query(User).order_by(User.id).first()
                assert user is not None
                user_id = user.id
        else:
            db, blobs, user_id = demo_db(folder, "trials")
        name = f"trials-bench-{args.seed}-{args.scale:g}"
        t0 = time.perf_counter()
        with db.write_session() as session:
            user = session.get(User, user_id)
            assert user is not None
            report = build_benchmark(
                session, blobs, name, user, seed=args.seed + 101, scale=args.scale, workers=args.workers
            )
            session.commit()
        print(
            f"benchmark.build_s: {time.perf_counter() - t0:.0f} ({report.scenes_written} scenes written, "
            f"{report.candidates_rendered} candidates rendered, {args.workers} workers)"
        )
        for method in methods:
            request = TrialsRequest(
                name,
                method,
                perception=args.perception,
                model_id=args.model_id if args.perception == "fcn" else None,
                object_model_id=args.object_model_id if args.perception == "fcn" and method is Method.active else None,
                seed=args.seed,
                workers=args.workers,
                keyframes=args.keyframes or args.pictures is not None,
                sleep=not args.no_sleep,
            )
            t0 = time.perf_counter()
            done = run_trials(db, blobs, request, None)
            wall = time.perf_counter() - t0
            print(f"trials.{method.value}.s: {wall:.0f} ({done.ran} trials, {done.retried} retries)")
            print(f"trials.{method.value}.per_s: {(done.ran + done.retried) / wall:.2f} ({args.workers} workers)")
        with db.read_session() as session:
            table = trials_table(session, name, perception=args.perception)
        print_table(table)
        print(f"total_min: {(time.perf_counter() - started) / 60:.1f}")
        if args.pictures is not None:
            args.pictures.mkdir(parents=True, exist_ok=True)
            plot(table, args.pictures / "trials-plot.png")
            strip(db, blobs, args.pictures / "trial-strip.png")
        db.dispose()
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
