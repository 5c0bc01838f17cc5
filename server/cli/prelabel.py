"""``textpnp prelabel train|run|models|import|predict``: the pre-labeller from the command line.

Training and pre-labelling run here, in this process, as jobs recorded in the catalog (so the web UI sees them
and their progress) with a progress bar; Ctrl-C cancels the job and keeps what a run already stored.
``prelabel run --scheduler`` has a Dask cluster predict while this process stores the drafts.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from tqdm import tqdm

from server.cli import common
from server.db.engine import Database
from server.db.enums import JobStatus, ModelKind
from server.jobs_runner import run_job, worker_name
from server.services import jobs
from server.services.datasets import dataset_by_name
from server.services.prelabel_models import import_model, list_models

app = typer.Typer(
    help="The FCN pre-labeller: train on accepted labels, pre-label the rest as drafts.", no_args_is_help=True
)


def _dataset_id(db: Database, name: str) -> int:
    with db.read_session() as session:
        dataset = dataset_by_name(session, name)
        if dataset is None:
            raise common.fail(f"dataset: no dataset named {name!r}")
        return dataset.id


def _as_job(db: Database, kind: str, params: dict[str, Any], work: Callable[[int, int, Any], dict[str, Any]]) -> Any:
    """Record a job, run ``work(job_id, user_id, report)`` under a progress bar, fail the command if it failed."""
    worker = worker_name("cli")
    with db.write_session() as session:
        user = common.admin_user(session)
        job = jobs.create_job(session, kind, params, user, worker=worker)  # ours: no job worker takes it
        job_id, user_id = job.id, user.id
    bar = tqdm(
        total=1000, desc=kind, unit="‰", bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining} {postfix}"
    )

    def progress(fraction: float, message: str) -> None:
        bar.n = round(1000 * fraction)
        bar.set_postfix_str(message, refresh=True)

    try:
        status, result = run_job(
            db, job_id, lambda report: work(job_id, user_id, report), progress, worker=worker, claimed=True
        )
    except KeyboardInterrupt:
        bar.close()
        raise common.fail(f"job {job_id} cancelled") from None
    bar.close()
    if status is not JobStatus.succeeded:
        raise common.fail(f"job {job_id} {status.value}: {result}")
    return result


@app.command()
def train(
    dataset: Annotated[str, typer.Option(help="Dataset whose accepted (or synthetic) labels train the net.")],
    kind: Annotated[
        ModelKind, typer.Option(help="object (object / background) or brandname (upright brand names, their product).")
    ],
    epochs: Annotated[int | None, typer.Option(help="Epochs; default: about --steps optimiser steps.")] = None,
    steps: Annotated[
        int | None,
        typer.Option(
            help="Optimiser steps (batches of 8 views) when --epochs is not given; default 2000 (object), "
            "1500 (brandname)."
        ),
    ] = None,
    max_views: Annotated[int | None, typer.Option(help="Train on at most this many labelled views.")] = None,
    holdout: Annotated[float, typer.Option(help="Fraction of labelled views held out to score the model.")] = 0.1,
    depth: Annotated[bool, typer.Option(help="Use depth as an extra input channel (object nets).")] = True,
    seed: Annotated[int, typer.Option(help="Seed of the split, the initial weights and the augmentation.")] = 0,
    name: Annotated[str | None, typer.Option(help="Model name.")] = None,
    device: Annotated[str, typer.Option(help="Torch device to train on: cpu, or cuda where a GPU is.")] = "cpu",
) -> None:
    """Train a pre-labeller from scratch and register it; prints the model id and its held-out IoU."""
    from server.services.prelabel_train import TrainRequest, train_model

    s = common.settings()
    common.upgrade(s)
    db, blobs = common.database(s), common.blobs(s)
    request = TrainRequest(
        dataset_id=_dataset_id(db, dataset),
        kind=kind,
        epochs=epochs,
        steps=steps,
        holdout=holdout,
        max_views=max_views,
        seed=seed,
        depth=depth,
        name=name,
        device=device,
    )
    common.run(request.check)
    params = {
        "dataset": dataset,
        "dataset_id": request.dataset_id,
        "kind": kind.value,
        "epochs": epochs,
        "steps": request.optimiser_steps,
    }
    result = _as_job(
        db, "prelabel-train", params, lambda job, user, report: train_model(db, blobs, request, user, report, job)
    )
    db.dispose()
    iou = result["heldout_iou"]
    typer.echo(
        f"model {result['model_id']}: trained on {result['train_views']} views in {result['train_seconds']:.1f} s, "
        f"held-out IoU {'—' if iou is None else f'{iou:.3f}'}"
    )


@app.command("run")
def run_(
    dataset: Annotated[str, typer.Option(help="Dataset to pre-label.")],
    model: Annotated[int, typer.Option(help="Model id (see `textpnp prelabel models`).")],
    limit: Annotated[int | None, typer.Option(help="Pre-label at most this many views.")] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            help="Predict on a Dask cluster, e.g. tcp://host:8786 (its workers read the blob dir at the same "
            "path: docs/prelabel-cluster.md); the drafts are stored here."
        ),
    ] = None,
) -> None:
    """Store the model's predictions as draft labels on every view without labels of its kind (resumable)."""
    from server.services.prelabel_run import prelabel_dataset

    s = common.settings()
    common.upgrade(s)
    db, blobs = common.database(s), common.blobs(s)
    dataset_id = _dataset_id(db, dataset)
    client = common.dask_client(scheduler)
    params = {"dataset": dataset, "dataset_id": dataset_id, "model_id": model, "limit": limit, "scheduler": scheduler}
    try:
        result = _as_job(
            db,
            "prelabel-run",
            params,
            lambda _, user, report: prelabel_dataset(db, blobs, dataset_id, model, user, report, limit, client),
        )
    finally:
        db.dispose()
        if client is not None:
            client.close()
    dropped = result.get("labels_dropped", 0)
    refused = f"; {dropped} refused by the label checks (see the log)" if dropped else ""
    typer.echo(
        f"{result['labels']} draft label(s) on {result['views']} view(s) in {result['seconds']:.1f} s "
        f"({result['views_per_s']} views/s){refused}"
    )


@app.command()
def predict(
    dataset: Annotated[str, typer.Option(help="Dataset (e.g. a benchmark) to segment.")],
    model: Annotated[int, typer.Option(help="Brand-name model id.")],
    out: Annotated[
        Path,
        typer.Option(help="Folder for <scene>/<index:04d>.png class maps (`textpnp eval segmentation --pred`)."),
    ],
) -> None:
    """Run the brand-name segmenter (4 rotations) over a dataset and write its class maps."""
    from server.services.prelabel_run import brand_maps

    s = common.settings()
    common.upgrade(s)
    db, blobs = common.database(s), common.blobs(s)
    dataset_id = _dataset_id(db, dataset)
    params = {"dataset": dataset, "dataset_id": dataset_id, "model_id": model, "out": str(out)}
    result = _as_job(
        db, "prelabel-predict", params, lambda _, __, report: brand_maps(db, blobs, dataset_id, model, out, report)
    )
    db.dispose()
    typer.echo(f"{result['views']} class map(s) written to {out}")


@app.command()
def models(
    kind: Annotated[ModelKind | None, typer.Option(help="Only models of this kind.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
) -> None:
    """List the registered models with what trained them and their held-out IoU."""
    with common.session(write=False) as session:
        rows, count = list_models(session, 0, 1000, kind)
        listed = [
            {
                "id": m.id,
                "name": m.name,
                "kind": m.kind.value,
                "dataset_id": m.dataset_id,
                "labels": len(m.trained_on),
                "heldout_iou": m.metrics.get("heldout_iou"),
                "train_seconds": m.metrics.get("train_seconds"),
                "created_at": m.created_at.isoformat(),
            }
            for m in rows
        ]
    if as_json:
        typer.echo(json.dumps(listed, indent=2))
        return
    for m in listed:
        iou = m["heldout_iou"]
        typer.echo(
            f"{m['id']:>4}  {m['kind']:<9}  {m['name']:<40}  {m['labels']:>6} labels  "
            f"held-out IoU {'—' if iou is None else f'{iou:.3f}'}"
        )
    typer.echo(f"{count} model(s)")


@app.command("import")
def import_(
    file: Annotated[Path, typer.Argument(help="A textpnp-prelabel checkpoint (.pt).")],
    name: Annotated[str, typer.Option(help="Model name.")],
) -> None:
    """Register your own checkpoint after checking it loads (corrupt or mismatched files are refused)."""
    if not file.is_file():
        raise common.fail(f"file: {file} does not exist")
    s = common.settings()
    with common.session(write=True, s=s) as session:
        model = common.run(import_model, session, common.blobs(s), file.read_bytes(), name, common.admin_user(session))
        typer.echo(f"model {model.id}: {model.kind.value} model {model.name!r} imported")
