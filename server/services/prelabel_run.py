"""Pre-labelling a dataset with a model: predict, outline (mask → polygon), store as draft labels.

Views are handled in chunks, each written in one transaction, so a cancelled or interrupted run keeps what it
finished and a re-run continues with the views still unlabelled. Decoding runs in threads ahead of the net.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray
from sqlalchemy import select

from labeling.formats.model import prediction_map_path
from labeling.masks import mask_polygon
from labeling.prelabel.brandnames import class_map, segment_brandnames
from labeling.prelabel.inputs import object_input
from labeling.prelabel.nets import Net, UNet
from labeling.prelabel.objects import ViewImages, predict_objects
from labeling.vocabulary import LabelKind, LabelSource, LabelStatus
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import ModelKind
from server.db.models import Product, Scene, User, View
from server.schemas.labels import LabelFields
from server.services.datasets import get_dataset
from server.services.errors import Cancelled, InvalidInput
from server.services.labels import add_labels
from server.services.prelabel_data import ViewRef, decode_colour, load_view, prefetch, unlabelled_views
from server.services.prelabel_models import load_net

log = logging.getLogger(__name__)
Report = Callable[[float, str], bool]
T = TypeVar("T")

CHUNK = 32
TOLERANCE_PX = 1.0  # polygon simplification: ≤ 1 px from the mask's outline
# kind, product, instance, polygon, score, reading direction (brand names)
Draft = tuple[LabelKind, int | None, int, list[list[list[float]]], float, float | None]


def _chunks(items: Iterator[T], size: int) -> Iterator[list[T]]:
    chunk: list[T] = []
    for item in items:
        chunk.append(item)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def _polygon(mask: NDArray[np.bool_]) -> list[list[list[float]]]:
    return [[[x, y] for x, y in part] for part in mask_polygon(mask, TOLERANCE_PX, min_area_px=4.0)]


def _object_drafts(net: UNet, loaded: Sequence[tuple[ViewRef, ViewImages]]) -> list[list[Draft]]:
    out = []
    for (ref, _), found in zip(loaded, predict_objects(net, [v for _, v in loaded]), strict=True):
        single = ref.objects[0] if len(ref.objects) == 1 else None
        drafts: list[Draft] = []
        for i, m in enumerate(found):
            instance, product = single if single else (i + 1, None)
            polygon = _polygon(m.mask)
            if polygon:
                drafts.append((LabelKind.object, product, instance, polygon, m.score, None))
        out.append(drafts)
    return out


def _brand_drafts(
    net: Net, loaded: Sequence[tuple[ViewRef, ViewImages]], product_ids: dict[str, int]
) -> list[list[Draft]]:
    out = []
    for ref, view in loaded:
        instance_of: dict[int, int] = {}
        for instance, product_id in ref.objects:  # a brand draft names the scene's instance of its product
            instance_of.setdefault(product_id, instance)
        drafts: list[Draft] = []
        for m in segment_brandnames(net, view.colour):
            product = product_ids.get(m.product)
            polygon = _polygon(m.mask)
            if polygon:
                instance = instance_of.get(product, 0) if product is not None else 0
                reading = round(m.reading_deg, 3)
                drafts.append((LabelKind.brandname, product, instance, polygon, m.score, reading))
        out.append(drafts)
    return out


def _write(
    db: Database, chunk: Sequence[tuple[ViewRef, ViewImages]], drafts: list[list[Draft]], user_id: int | None
) -> tuple[int, int]:
    """Store a chunk's drafts in one short transaction; returns (written, dropped: refused by the label checks)."""
    written = dropped = 0
    with db.write_session() as session:
        user = session.get(User, user_id) if user_id is not None else None
        if user is None:
            raise InvalidInput("user", "a pre-labelling run needs the user it writes drafts for")
        for (ref, _), view_drafts in zip(chunk, drafts, strict=True):
            view = session.get(View, ref.id)
            if view is None:  # deleted while we predicted
                continue
            fields = [
                LabelFields(
                    kind=kind,
                    product_id=product,
                    instance=instance,
                    polygon=polygon,
                    source=LabelSource.prelabel,
                    status=LabelStatus.draft,
                    score=round(min(max(score, 0.0), 1.0), 4),
                    reading_deg=reading,
                )
                for kind, product, instance, polygon, score, reading in view_drafts
            ]
            added, problems = add_labels(session, view, fields, user)
            for problem in problems:
                log.warning("view %d: a draft left out: %s", view.id, problem.message)
            written += len(added)
            dropped += len(problems)
        session.commit()
    return written, dropped


def prelabel_dataset(
    db: Database,
    blobs: BlobStore,
    dataset_id: int,
    model_id: int,
    user_id: int | None,
    report: Report,
    limit: int | None = None,
) -> dict[str, Any]:
    """Store the model's drafts on every view of the dataset without labels of its kind; returns counts."""
    start = time.perf_counter()
    with db.read_session() as session:
        get_dataset(session, dataset_id)
        net = load_net(session, blobs, model_id)
        kind = LabelKind.object if net.config.kind == ModelKind.object.value else LabelKind.brandname
        refs = unlabelled_views(session, dataset_id, kind, limit)
        product_ids = dict(session.execute(select(Product.slug, Product.id)).all())
    total = len(refs)
    views = labels = dropped = 0
    report(0.0, f"{total} views to pre-label")
    config = net.config

    def load(ref: ViewRef) -> tuple[ViewRef, ViewImages]:  # runs in a loader thread, ahead of the net
        _, colour, depth = load_view(blobs, ref, config.uses_depth)
        prepared = object_input(colour, depth, config.scale, config.uses_depth) if kind is LabelKind.object else None
        return ref, ViewImages(colour, depth, len(ref.objects) or None, prepared)

    for chunk in _chunks(prefetch(load, refs), CHUNK):
        if isinstance(net, UNet) and kind is LabelKind.object:
            drafts = _object_drafts(net, chunk)
        else:
            drafts = _brand_drafts(net, chunk, product_ids)
        stored, refused = _write(db, chunk, drafts, user_id)
        labels += stored
        dropped += refused
        views += len(chunk)
        rate = views / (time.perf_counter() - start)
        if not report(views / max(total, 1), f"views {views}/{total}, {rate:.1f} views/s"):
            raise Cancelled(f"cancelled after {views} of {total} views")
    seconds = time.perf_counter() - start
    return {
        "views": views,
        "labels": labels,
        "labels_dropped": dropped,  # drafts the label checks refused (e.g. a self-crossing outline), each logged
        "seconds": round(seconds, 2),
        "views_per_s": round(views / seconds, 1) if seconds else None,
    }


def brand_maps(
    db: Database, blobs: BlobStore, dataset_id: int, model_id: int, out: Path, report: Report
) -> dict[str, Any]:
    """Write the brand-name segmenter's class maps into ``out`` at ``prediction_map_path(scene, index)``, the
    one path template ``textpnp eval segmentation --pred`` reads (0 background, else the product's 1-based
    catalog position), for every view with a colour image."""
    with db.read_session() as session:
        get_dataset(session, dataset_id)
        net = load_net(session, blobs, model_id, ModelKind.brandname)
        catalog = {slug: i + 1 for i, slug in enumerate(session.scalars(select(Product.slug).order_by(Product.id)))}
        unknown = [c for c in net.config.classes if c not in catalog]
        if unknown:
            raise InvalidInput("model_id", f"the model's classes {unknown} are not in the catalog")
        rows = session.execute(
            select(View.id, Scene.name, View.index, View.colour_blob)
            .join(Scene, Scene.id == View.scene_id)
            .where(Scene.dataset_id == dataset_id, View.colour_blob.is_not(None))
            .order_by(View.id)
        ).all()
    for n, (_, scene, index, digest) in enumerate(rows):
        colour = decode_colour(blobs.get(str(digest)))
        classes = class_map(segment_brandnames(net, colour), colour.shape[:2], catalog)
        target = out / prediction_map_path(scene, index)
        target.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(target), classes)
        if not report((n + 1) / len(rows), f"views {n + 1}/{len(rows)}"):
            raise Cancelled()
    return {"views": len(rows), "out": str(out)}
