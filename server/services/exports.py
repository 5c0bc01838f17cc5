"""Exports: select views and labels with filters, split by scene, and write them in a training format.

Labels are exported by status (accepted only by default), kind and product; brand names that fail the
rotation-variant criterion are left out (the paper labels only those reading within ±45° of the horizontal,
not upside down, and at least half visible).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from labeling.criteria import meets_brandname_criterion
from labeling.formats.bop import ProductModel
from labeling.formats.export import FORMATS, write_export
from labeling.formats.model import ExportLabel, ExportObject, ExportView
from labeling.formats.sinks import open_sink
from labeling.splits import SplitError, kfold_by_scene, parse_ratios, split_by_scene
from labeling.vocabulary import Environment, LabelKind, LabelStatus, Subset, ViewStatus
from server.blobs import BlobStore
from server.db.models import Dataset, Label, Product, Scene, SceneObject, View
from server.services.errors import InvalidInput
from server.services.queries import get_or_404


@dataclass(frozen=True)
class ExportRequest:
    """What to export. ``split`` is ``name=ratio,…``; ``kfold`` > 1 makes k scene-grouped folds instead."""

    format: str
    dataset_id: int
    subsets: tuple[Subset, ...] = ()
    environment: Environment | None = None
    statuses: tuple[LabelStatus, ...] = (LabelStatus.accepted,)
    kinds: tuple[LabelKind, ...] = ()
    products: tuple[str, ...] = ()
    split: str | None = None
    kfold: int | None = None
    seed: int = 0
    include_failing_brandnames: bool = False
    extra: dict[str, str] = field(default_factory=dict)


def catalog_products(session: Session) -> list[str]:
    """Product slugs in catalog (id) order: the masks' and BOP's 1-based class follows it."""
    return list(session.scalars(select(Product.slug).order_by(Product.id)))


def catalog_entries(session: Session) -> list[tuple[int, str]]:
    """(product id, slug) in catalog (id) order: what ``categories_for`` numbers categories from."""
    return [(int(pid), slug) for pid, slug in session.execute(select(Product.id, Product.slug).order_by(Product.id))]


def product_models(session: Session) -> dict[str, ProductModel]:
    """Each product's shape and size (mm) by slug: BOP's models and silhouettes."""
    rows = session.execute(select(Product.slug, Product.shape, Product.size_mm)).all()
    return {slug: ProductModel(shape.value, dict(size)) for slug, shape, size in rows}


def collect_views(
    session: Session, request: ExportRequest
) -> tuple[list[ExportView], dict[int, tuple[str, str | None]]]:
    """The export model of the selected views, and each view's (colour, depth) blob digests."""
    if request.format not in FORMATS:
        raise InvalidInput("format", f"must be one of {', '.join(FORMATS)}")
    get_or_404(session, Dataset, request.dataset_id, "dataset")
    slugs = dict(session.execute(select(Product.id, Product.slug)).all())
    unknown = [p for p in request.products if p not in slugs.values()]
    if unknown:
        raise InvalidInput("products", f"unknown product(s): {', '.join(unknown)}")
    scene_stmt = select(Scene.id, Scene.name, Scene.subset).where(Scene.dataset_id == request.dataset_id)
    if request.subsets:
        scene_stmt = scene_stmt.where(Scene.subset.in_(request.subsets))
    if request.environment is not None:
        scene_stmt = scene_stmt.where(Scene.environment == request.environment)
    scenes = {sid: (name, subset) for sid, name, subset in session.execute(scene_stmt).all()}
    objects: dict[int, list[ExportObject]] = defaultdict(list)
    for scene_id, product_id, instance, pose, facing in session.execute(
        select(
            SceneObject.scene_id,
            SceneObject.product_id,
            SceneObject.instance,
            SceneObject.T_world_obj,
            SceneObject.brand_facing,
        )
        .where(SceneObject.scene_id.in_(scenes))
        .order_by(SceneObject.instance)
    ).all():
        objects[scene_id].append(ExportObject(slugs[product_id], instance, pose, facing.value if facing else None))
    view_rows = session.execute(
        select(
            View.id,
            View.scene_id,
            View.index,
            View.width,
            View.height,
            View.fx,
            View.fy,
            View.cx,
            View.cy,
            View.colour_format,
            View.colour_blob,
            View.depth_blob,
            View.T_world_cam,
        )
        .where(View.scene_id.in_(scenes), View.status == ViewStatus.ok)
        .order_by(View.scene_id, View.index)
    ).all()
    label_stmt = (
        select(
            Label.id,
            Label.view_id,
            Label.kind,
            Label.product_id,
            Label.instance,
            Label.polygon,
            Label.status,
            Label.source,
            Label.score,
            Label.visible_fraction,
            Label.angle_deg,
            Label.reading_deg,
            Label.reading_guessed,
        )
        .join(View, View.id == Label.view_id)
        .where(View.scene_id.in_(scenes))
    )
    if request.statuses:
        label_stmt = label_stmt.where(Label.status.in_(request.statuses))
    if request.kinds:
        label_stmt = label_stmt.where(Label.kind.in_(request.kinds))
    if request.products:
        wanted = [pid for pid, slug in slugs.items() if slug in request.products]
        label_stmt = label_stmt.where(Label.product_id.in_(wanted))
    labels: dict[int, list[ExportLabel]] = defaultdict(list)
    for lid, vid, kind, pid, inst, polygon, status, source, score, visible, angle, reading, guessed in session.execute(
        label_stmt.order_by(Label.id)
    ).all():
        failing = kind is LabelKind.brandname and (reading is None or not meets_brandname_criterion(reading, visible))
        if failing and not request.include_failing_brandnames:
            continue
        parts = [[(float(x), float(y)) for x, y in part] for part in polygon]
        labels[vid].append(
            ExportLabel(
                lid,
                kind.value,
                slugs.get(pid) if pid else None,
                inst,
                parts,
                status.value,
                source.value,
                score,
                visible,
                angle,
                reading,
                guessed,
            )
        )
    views: list[ExportView] = []
    blobs: dict[int, tuple[str, str | None]] = {}
    for vid, sid, index, w, h, fx, fy, cx, cy, fmt, colour, depth, pose in view_rows:
        name, subset = scenes[sid]
        views.append(
            ExportView(
                vid,
                sid,
                name,
                index,
                w,
                h,
                fx,
                fy,
                cx,
                cy,
                "jpg" if fmt == "jpeg" else "png",
                depth is not None,
                subset.value if subset else None,
                pose,
                tuple(labels.get(vid, ())),
                tuple(objects.get(sid, ())),
            )
        )
        blobs[vid] = (colour or "", depth)
    return views, blobs


def splits_for(views: list[ExportView], request: ExportRequest) -> dict[str, set[int]] | None:
    scene_ids = {v.scene_id for v in views}
    try:
        if request.kfold:
            return kfold_by_scene(scene_ids, request.kfold, request.seed)
        if request.split:
            return split_by_scene(scene_ids, parse_ratios(request.split), request.seed)
    except SplitError as exc:
        field_name, _, message = str(exc).partition(": ")
        raise InvalidInput(field_name, message) from None
    return None


def check_request(session: Session, request: ExportRequest) -> None:
    """Raise :class:`InvalidInput` for a request that cannot export (bad filters, split, or nothing to export)."""
    views, _ = collect_views(session, request)
    if not views:
        raise InvalidInput("dataset_id", "no views match the filters")
    splits_for(views, request)


def run_export(
    session: Session,
    blobs: BlobStore,
    request: ExportRequest,
    target: Path,
    progress: Callable[[int, int], bool | None] | None = None,
) -> dict[str, object]:
    """Write the export to ``target`` (a folder, or a zip when it ends in .zip); returns its manifest."""
    views, digests = collect_views(session, request)
    if not views:
        raise InvalidInput("dataset_id", "no views match the filters")
    splits = splits_for(views, request)

    def load(view: ExportView) -> tuple[bytes, bytes | None]:
        colour, depth = digests[view.id]
        return blobs.get(colour), blobs.get(depth) if depth else None

    try:
        sink = open_sink(target)
    except FileExistsError as exc:
        raise InvalidInput("out", str(exc)) from None
    with sink:
        entries = catalog_entries(session)
        return write_export(
            request.format,
            views,
            [s for _, s in entries],
            sink,
            load,
            splits,
            progress,
            [i for i, _ in entries],
            product_models(session) if request.format == "bop" else None,
        )
