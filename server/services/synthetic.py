"""Virtual datasets: the catalog's products handed to synth's renderer, and the scenes it yields written back
through the catalog services, each scene in one transaction (whole or not at all)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable
from concurrent.futures import Executor
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from labeling.records import LabelRecord, ObjectRecord
from labeling.vocabulary import Environment, LabelSource, LabelStatus, Subset, ViewStatus
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.db.models import Product, Scene, User
from server.schemas.datasets import DatasetCreate
from server.schemas.labels import LabelFields
from server.schemas.scenes import SceneCreate, SceneObjectIn
from server.schemas.views import Intrinsics, ViewMeta
from server.services.datasets import create_dataset, dataset_by_name
from server.services.errors import InvalidInput
from server.services.labels import add_shared_labels
from server.services.scenes import create_scene
from server.services.views import create_view
from synth.generate import (
    AUGMENTATIONS_PER_VIEW,
    CatalogProduct,
    GenerateRequest,
    SceneRecord,
    render_scenes,
    scene_name,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class GenerateReport:
    dataset_id: int
    scenes_written: int
    scenes_skipped: int
    views_written: int
    seconds: float
    labels_dropped: int = 0  # automatic labels the label checks refused (each logged with its scene and view)


def load_catalog(session: Session, blobs: BlobStore) -> list[CatalogProduct]:
    """The textured products in catalog order, with their textures as files of the blob store."""
    rows = session.scalars(select(Product).order_by(Product.id)).all()
    catalog = [
        CatalogProduct(
            p.slug,
            p.shape.value,
            p.size_mm,
            p.brand_region,
            p.barcode_region,
            {face: str(blobs.path(digest)) for face, digest in p.textures.items()},
        )
        for p in rows
        if p.textures
    ]
    if not catalog:
        raise InvalidInput("products", "the catalog has no textured products: run `textpnp synth products demo` first")
    return catalog


def scene_objects(objects: Iterable[ObjectRecord], product_ids: dict[str, int]) -> list[SceneObjectIn]:
    """A rendered scene's objects (pose in the tote frame, mm; brand facing) as the scene service takes them."""
    return [
        SceneObjectIn(
            product_id=product_ids[o.product],
            instance=o.instance,
            T_world_obj=o.T_world_obj,
            brand_facing=o.brand_facing,
        )
        for o in objects
    ]


def synthetic_label_fields(
    labels: Iterable[LabelRecord], product_of: dict[int, int], status: LabelStatus
) -> list[LabelFields]:
    """Rendered labels as the label service takes them: source synthetic, the instance's product, the visible
    fraction to 4 decimals and the reading direction to 0.001°."""
    return [
        LabelFields(
            kind=label.kind,
            product_id=product_of[label.instance],
            instance=label.instance,
            polygon=label.parts,
            source=LabelSource.synthetic,
            status=status,
            visible_fraction=None if label.visible_fraction is None else round(label.visible_fraction, 4),
            reading_deg=None if label.reading_deg is None else round(label.reading_deg, 3),
        )
        for label in labels
    ]


def write_scene(
    session: Session,
    blobs: BlobStore,
    dataset_id: int,
    record: SceneRecord,
    user: User,
    *,
    subset: Subset | None = None,
    status: LabelStatus = LabelStatus.draft,
) -> tuple[int, int]:
    """Write a rendered scene, its views, their augmented children and all labels in one short transaction.

    Returns (views written, labels dropped). A label whose outline the service refuses is logged, counted and
    left out; the scene itself is never half-written. ``subset`` tags a benchmark scene; ``status`` is its labels'
    (a benchmark's are accepted: they are the ground truth).
    """
    product_ids = dict(session.execute(select(Product.slug, Product.id)).all())
    try:
        scene = create_scene(
            session,
            SceneCreate(
                dataset_id=dataset_id,
                name=record.name,
                environment=Environment.virtual,
                subset=subset,
                seed=record.seed,
                objects=scene_objects(record.objects, product_ids),
            ),
            commit=False,
        )
        product_of = {o.instance: product_ids[o.product] for o in record.objects}
        written = dropped = 0
        base_count = len(record.views)
        for view in record.views:
            meta = ViewMeta(
                scene_id=scene.id,
                index=view.index,
                intrinsics=Intrinsics(**view.intrinsics),
                T_world_cam=view.T_world_cam,
            )
            size = (int(view.intrinsics["width"]), int(view.intrinsics["height"]))
            row = create_view(session, blobs, meta, view.colour_png, view.depth_png, commit=False, encoded_size=size)
            children = [row]
            for k, (name, png) in enumerate(view.augmented):
                child = ViewMeta(
                    scene_id=scene.id,
                    index=base_count + view.index * AUGMENTATIONS_PER_VIEW + k,
                    status=ViewStatus.ok,
                    intrinsics=Intrinsics(**view.intrinsics),
                    T_world_cam=view.T_world_cam,
                    augmentation=name,
                    parent_view_id=row.id,
                )
                children.append(
                    create_view(session, blobs, child, png, view.depth_png, commit=False, encoded_size=size)
                )
            fields = synthetic_label_fields(view.labels, product_of, status)
            _, problems = add_shared_labels(session, children, fields, user)
            for problem in problems:
                log.warning("%s view %d: a label left out: %s", record.name, view.index, problem.message)
            dropped += len(problems)
            written += len(children)
        session.commit()
    except BaseException:
        session.rollback()
        raise
    return written, dropped


def generate(
    session: Session,
    blobs: BlobStore,
    request: GenerateRequest,
    user: User,
    progress: Callable[[int, int, int], None] | None = None,
    executor: Executor | None = None,
) -> GenerateReport:
    """Generate ``request.scenes`` scenes into the dataset (kind virtual train), skipping those already there.

    ``progress(done, total, views)`` is called after each scene is written. ``executor`` (any
    ``concurrent.futures`` Executor: a process pool by default, a Dask cluster's) runs the rendering.
    """
    if request.scenes < 1 or request.views < 1 or request.objects < 1:
        raise InvalidInput("scenes", "scenes, views and objects must be at least 1")
    if not 0.0 <= request.brand_down <= 1.0:
        raise InvalidInput("brand_down", "is a probability in [0, 1]")
    if request.camera not in ("sphere", "overhead") or (request.camera == "overhead" and request.views != 1):
        raise InvalidInput("camera", "is 'sphere' (views on the view sphere) or 'overhead' (exactly one view)")
    start = time.perf_counter()
    catalog = load_catalog(session, blobs)
    dataset = dataset_by_name(session, request.dataset) or create_dataset(
        session, DatasetCreate(name=request.dataset, kind=DatasetKind.virtual_train)
    )
    dataset_id = dataset.id
    done = set(session.scalars(select(Scene.name).where(Scene.dataset_id == dataset_id)))
    todo = [n for n in range(request.scenes) if scene_name(n) not in done]
    # End the reading transaction before rendering: on SQLite a write session holds the database's write lock
    # from its first statement, and the renderer may take minutes; each scene is written in a transaction of its own.
    session.commit()
    written = views = dropped = 0
    if progress:
        progress(request.scenes - len(todo), request.scenes, 0)
    for record in render_scenes(todo, request, catalog, executor):
        scene_views, scene_dropped = write_scene(session, blobs, dataset_id, record, user)
        views += scene_views
        dropped += scene_dropped
        written += 1
        if progress:
            progress(request.scenes - len(todo) + written, request.scenes, views)
    seconds = time.perf_counter() - start
    return GenerateReport(dataset_id, written, request.scenes - len(todo), views, seconds, dropped)
