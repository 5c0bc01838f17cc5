"""``textpnp export``, ``textpnp import`` and ``textpnp eval``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer
from sqlalchemy.orm import Session
from tqdm import tqdm

from labeling.formats.export import FORMATS
from labeling.formats.mapping import LabelMapping, MappingError
from labeling.metrics.brandname import format_table2, table2_csv, table2_json
from labeling.vocabulary import Environment, LabelKind, LabelStatus, Subset
from server.cli import common
from server.services.datasets import dataset_by_name
from server.services.evaluation import evaluate_coco, evaluate_perception, evaluate_segmentation, missing_message
from server.services.exports import ExportRequest, run_export
from server.services.imports import import_dataset

import_app = typer.Typer(help="Import labelled images (LabelMe, COCO).", no_args_is_help=True)
eval_app = typer.Typer(help="Evaluate predictions against a dataset's accepted labels.", no_args_is_help=True)


def _dataset_id(session: Session, name: str) -> int:
    dataset = dataset_by_name(session, name)
    if dataset is None:
        raise common.fail(f"dataset: no dataset named {name!r}")
    return dataset.id


def export(
    fmt: Annotated[str, typer.Argument(metavar="FORMAT", help=f"One of {', '.join(FORMATS)}.")],
    dataset: Annotated[str, typer.Option(help="Dataset name.")],
    out: Annotated[Path, typer.Option(help="Output folder (must not exist or be empty), or a .zip file.")],
    subset: Annotated[list[Subset] | None, typer.Option(help="Benchmark subsets (repeatable).")] = None,
    environment: Annotated[Environment | None, typer.Option(help="real or virtual.")] = None,
    status: Annotated[list[LabelStatus] | None, typer.Option(help="Label statuses (default: accepted).")] = None,
    kind: Annotated[list[LabelKind] | None, typer.Option(help="Label kinds (default: all).")] = None,
    product: Annotated[list[str] | None, typer.Option(help="Product slugs (default: all).")] = None,
    split: Annotated[str | None, typer.Option(help="Scene-grouped split, e.g. train=0.8,val=0.1,test=0.1.")] = None,
    kfold: Annotated[int | None, typer.Option(help="k scene-grouped folds instead of --split.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the split.")] = 0,
    include_failing_brandnames: Annotated[
        bool, typer.Option(help="Keep brand names outside ±45° or < 50% visible.")
    ] = False,
) -> None:
    """Export FORMAT (coco, labelme, masks, bop, yolo, cvat) of a dataset to a folder or zip."""
    if fmt not in FORMATS:
        raise common.fail(f"FORMAT: must be one of {', '.join(FORMATS)}, got {fmt!r}")
    with common.session(write=False) as session:
        request = ExportRequest(
            format=fmt,
            dataset_id=_dataset_id(session, dataset),
            subsets=tuple(subset or ()),
            environment=environment,
            statuses=tuple(status or (LabelStatus.accepted,)),
            kinds=tuple(kind or ()),
            products=tuple(product or ()),
            split=split,
            kfold=kfold,
            seed=seed,
            include_failing_brandnames=include_failing_brandnames,
        )
        bar = tqdm(total=0, unit="view", desc=f"export {fmt}")

        def progress(done: int, total: int) -> bool:
            bar.total = total
            bar.update(done - bar.n)
            return True

        try:
            manifest = common.run(run_export, session, common.blobs(common.settings()), request, out, progress)
        finally:
            bar.close()
    typer.echo(f"{out}: {manifest['views']} view(s), {manifest['labels']} label(s), splits {manifest['splits']}")


def _import(
    fmt: str, path: Path, dataset: str, mapping: Path | None, images: Path | None, dry_run: bool, status: LabelStatus
) -> None:
    common.checked_name(dataset, "--dataset")
    try:
        label_mapping = LabelMapping.load(mapping)
    except MappingError as exc:
        raise common.fail(f"mapping: {exc}") from None
    bar = tqdm(total=0, unit="view", desc=f"import {fmt}", disable=dry_run)

    def progress(done: int, total: int, scene: str) -> None:
        bar.total = total
        bar.set_postfix_str(scene, refresh=False)
        bar.update(done - bar.n)

    with common.session(write=True) as session, bar:
        summary = common.run(
            import_dataset,
            session,
            common.blobs(common.settings()),
            fmt,
            path,
            dataset,
            common.admin_user(session),
            mapping=label_mapping,
            images_dir=images,
            dry_run=dry_run,
            status=status,
            progress=progress,
        )
    for line in summary.lines():
        typer.echo(line)


@import_app.command("labelme")
def import_labelme(
    path: Annotated[Path, typer.Argument(help="Folder (or zip) of LabelMe .json files with their images.")],
    dataset: Annotated[str, typer.Option(help="Dataset name; created when missing.")],
    mapping: Annotated[Path | None, typer.Option(help="JSON: label → {kind, product} or null.")] = None,
    dry_run: Annotated[bool, typer.Option(help="Check and report, store nothing.")] = False,
    status: Annotated[LabelStatus, typer.Option(help="Status of the imported labels.")] = LabelStatus.accepted,
) -> None:
    """Import LabelMe files: every file checked first (any problem, reported with its file and field, stores
    nothing), then written scene by scene; a re-run continues where an interrupted one stopped."""
    _import("labelme", path, dataset, mapping, None, dry_run, status)


@import_app.command("coco")
def import_coco(
    path: Annotated[Path, typer.Argument(help="COCO instances .json (or a zip holding one with its images).")],
    dataset: Annotated[str, typer.Option(help="Dataset name; created when missing.")],
    mapping: Annotated[Path | None, typer.Option(help="JSON: category name → {kind, product} or null.")] = None,
    images: Annotated[
        Path | None, typer.Option(help="Folder the file_names are relative to (default: the JSON's).")
    ] = None,
    dry_run: Annotated[bool, typer.Option(help="Check and report, store nothing.")] = False,
    status: Annotated[LabelStatus, typer.Option(help="Status of the imported labels.")] = LabelStatus.accepted,
) -> None:
    """Import a COCO file (polygons and RLE): checked whole first, then written scene by scene; re-runs resume."""
    _import("coco", path, dataset, mapping, images, dry_run, status)


CategoriesOption = Annotated[
    Path | None,
    typer.Option(
        help="The export the results were made against: a COCO file of it (its image ids and category ids), or its "
        "export.json, folder or zip (its category ids; image ids are then view ids); default: the current catalog's "
        "categories and view ids."
    ),
]


@eval_app.command("segmentation")
def eval_segmentation(
    dataset: Annotated[str, typer.Option(help="Benchmark dataset name.")],
    pred: Annotated[
        Path, typer.Option(help="COCO results .json or a folder of <scene>/<index:04d>.png brand-name maps.")
    ],
    output: Annotated[str, typer.Option(help="table, json or csv.")] = "table",
    coco: Annotated[bool, typer.Option(help="Also print COCO AP per label kind.")] = False,
    categories: CategoriesOption = None,
) -> None:
    """Table II of the brand-name paper: per subset, F-score, visible brand names, IoU < 0.5, mean IoU, Δθ."""
    if output not in ("table", "json", "csv"):
        raise common.fail(f"output: must be table, json or csv, got {output!r}")
    with common.session(write=False) as session:
        dataset_id = _dataset_id(session, dataset)
        result = common.run(evaluate_segmentation, session, dataset_id, pred, categories)
        ap = common.run(evaluate_coco, session, dataset_id, pred, categories) if coco else None
    typer.echo({"table": format_table2, "json": table2_json, "csv": table2_csv}[output](result.rows))
    if result.missing:
        typer.echo(f"warning: {missing_message(result.missing)}", err=True)
    for iou_type, by_kind in (ap or {}).items():
        for kind, values in by_kind.items():
            typer.echo(f"COCO {iou_type} {kind}: " + ", ".join(f"{k} {v:.3f}" for k, v in values.items()))


@eval_app.command("perception")
def eval_perception(
    dataset: Annotated[str, typer.Option(help="Dataset name.")],
    pred: Annotated[Path, typer.Option(help="COCO results .json.")],
    kind: Annotated[LabelKind, typer.Option(help="Label kind scored per product.")] = LabelKind.object,
    folds: Annotated[int, typer.Option(help="Cross-validation folds, grouped by scene.")] = 5,
    categories: CategoriesOption = None,
) -> None:
    """NimbRo Picking's pixel-level and area-based box F1, informed and uninformed, with k-fold CV."""
    with common.session(write=False) as session:
        scores = common.run(
            evaluate_perception, session, _dataset_id(session, dataset), pred, kind, folds, categories=categories
        )
    if scores.missing:
        typer.echo(f"warning: {missing_message(scores.missing)}", err=True)
    for name, table in (("pixel F1", scores.pixel), ("box F1", scores.box)):
        typer.echo(
            f"{name}: " + ", ".join(f"{m} {f.f1:.3f} (P {f.precision:.3f}, R {f.recall:.3f})" for m, f in table.items())
        )
    for name, cv in scores.folds.items():
        typer.echo(f"{folds}-fold {name}: {cv.mean:.3f} ± {cv.std:.3f}  [{', '.join(f'{v:.3f}' for v in cv.folds)}]")
    typer.echo(
        json.dumps(
            {"pixel": {m: f.f1 for m, f in scores.pixel.items()}, "box": {m: f.f1 for m, f in scores.box.items()}}
        )
    )
