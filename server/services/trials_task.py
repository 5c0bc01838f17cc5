"""An APC-style work order run in the simulated cell: the items of one benchmark scene placed in their target bins
one after another (the scene is loaded once; each item starts where the previous ones left everything), then the
item-location report of where every object of the scene ended.

Units: seconds; poses in millimetres in the cell's world frame.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import select

from robot.cell_scene import load_scene
from robot.place_check import judge_place
from robot.shelf_bins import BinContents
from robot.sim_trial_run import TrialSpec, brand_facing_now, run_loaded
from robot.task_file import TaskFileError, load_task, location_report, resolve
from robot.trial_record import Method, TrialRecord
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Scene
from server.services.errors import InvalidInput
from server.services.robot_cell import scene_cell_objects
from server.services.trials_run import TrialsRequest, TrialWorker, WorkerConfig
from server.services.trials_store import benchmark_dataset

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TaskResult:
    """The records of the ordered items in order, and the item-location report."""

    records: list[TrialRecord]
    report: dict[str, Any]


def run_task(
    db: Database,
    blobs: BlobStore,
    task_file: Path,
    method: Method,
    *,
    perception: str = "truth",
    model_id: int | None = None,
    object_model_id: int | None = None,
    seed: int = 0,
    progress: Callable[[int, int, str], None] | None = None,
) -> TaskResult:
    """Carry out the work order in ``task_file`` with ``method``; a bad file is :class:`InvalidInput` naming the
    file's field (its JSON path)."""
    TrialsRequest("", method, (), perception, model_id, object_model_id, seed).check()  # the options a run takes
    config = WorkerConfig(db.url, str(blobs.root), "", perception, model_id, object_model_id, False)
    worker = TrialWorker(config)
    bins = [b.name for b in worker.description.shelf.bins]
    try:
        order = load_task(task_file, bins)
    except TaskFileError as exc:
        raise InvalidInput("task", str(exc)) from None
    with db.read_session() as session:
        # the file names the benchmark and its scene: a wrong one is the file's field, named with the file
        try:
            dataset = benchmark_dataset(session, order.benchmark)
        except InvalidInput as exc:
            raise InvalidInput("task", f"{task_file}: tote.benchmark: {exc.field_message}") from None
        try:
            objects = scene_cell_objects(session, blobs, dataset.name, order.scene)
        except InvalidInput as exc:
            raise InvalidInput("task", f"{task_file}: tote.scene: {exc.field_message}") from None
        scene = session.scalar(select(Scene).where(Scene.dataset_id == dataset.id, Scene.name == order.scene))
        subset = scene.subset.value if scene is not None and scene.subset is not None else "task"
    try:
        lines = resolve(order, [(o.instance, o.product.slug) for o in objects])
    except TaskFileError as exc:
        raise InvalidInput("task", f"{task_file}: {exc}") from None
    cell = worker.cell
    camera = load_scene(cell, objects, np.random.default_rng([seed, 0]))
    records = []
    try:
        perceiver = worker.perceiver_for(camera, {o.instance: o.product.slug for o in objects})
        contents = BinContents()  # the order's items share the shelf's bins
        for k, (instance, bin_name) in enumerate(lines, start=1):
            facing = brand_facing_now(cell, instance, worker.catalog[cell.products[instance].slug])
            spec = TrialSpec(method, order.scene, subset, instance, facing, bin_name, seed, perception)
            record = run_loaded(cell, camera, perceiver, spec, worker.description, worker.catalog, bins=contents)
            records.append(record)
            if progress is not None:
                what = "placed" if record.succeeded else (record.failure or "failed")
                progress(k, len(lines), f"#{instance} → {bin_name}: {what}")
        target = dict(lines)
        final: dict[int, tuple[str, str]] = {}
        for o in objects:
            verdict = judge_place(
                cell.object_poses()[o.instance],
                worker.catalog[o.product.slug],
                worker.description,
                target.get(o.instance, bins[0]),
            )
            final[o.instance] = (o.product.slug, verdict.where)
    finally:
        camera.close()
        worker.db.dispose()
    report = location_report(final, bins)
    report["work_order"] = [
        {"instance": i, "bin": b, "placed": r.succeeded, "failure": r.failure}
        for (i, b), r in zip(lines, records, strict=True)
    ]
    return TaskResult(records, report)
