"""Generating a virtual training set: scenes rendered in worker processes, each written whole or not at all.

A scene's random generator is seeded by (seed, scene number), so a run is deterministic whatever the number
of workers and the order scenes finish in, and a re-run skips the scenes already written (resume).
"""

from __future__ import annotations

import io
import logging
import multiprocessing
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image
from sqlalchemy import select
from sqlalchemy.orm import Session

from server.blobs import BlobStore
from server.db.enums import BrandFacing, DatasetKind, Environment, LabelKind, LabelSource, ViewStatus
from server.db.models import Product, Scene, User
from server.png import encode_png
from server.schemas.datasets import DatasetCreate
from server.schemas.labels import LabelFields
from server.schemas.scenes import SceneCreate, SceneObjectIn
from server.schemas.views import Intrinsics, ViewMeta
from server.services.datasets import create_dataset, dataset_by_name
from server.services.errors import InvalidInput
from server.services.labels import add_shared_labels
from server.services.scenes import create_scene
from server.services.views import create_view

log = logging.getLogger(__name__)
AUGMENTATIONS_PER_VIEW = 4


@dataclass(frozen=True)
class GenerateRequest:
    dataset: str
    scenes: int
    views: int = 54
    objects: int = 3
    duplicates: bool = False
    brand_down: float = 0.0
    augment: bool = True
    seed: int = 0
    workers: int = 1
    tote_mm: tuple[float, float, float] = (400.0, 300.0, 150.0)


@dataclass(frozen=True)
class CatalogProduct:
    slug: str
    shape: str
    size_mm: dict[str, float]
    brand_region: dict[str, Any] | None
    barcode_region: dict[str, Any] | None
    textures: dict[str, str]


@dataclass
class ViewResult:
    index: int
    T_world_cam: list[list[float]]
    intrinsics: dict[str, float]  # fx, fy, cx, cy, width, height (px)
    colour_png: bytes
    depth_png: bytes
    labels: list[tuple[str, int, list[list[list[float]]], float]]  # kind, instance, polygon, visible fraction
    augmented: list[tuple[str, bytes]] = field(default_factory=list)


@dataclass
class SceneResult:
    number: int
    name: str
    seed: int
    objects: list[tuple[str, int, list[list[float]], str]]  # slug, instance, T_world_obj, brand facing
    views: list[ViewResult]


def scene_name(number: int) -> str:
    return f"scene-{number:05d}"


_faces_cache: dict[str, Image.Image] = {}


def _faces(product: CatalogProduct, blob_root: Path) -> dict[str, Image.Image]:
    store = BlobStore(blob_root)
    out = {}
    for face, digest in product.textures.items():
        if digest not in _faces_cache:
            _faces_cache[digest] = Image.open(io.BytesIO(store.get(digest))).convert("RGB")
        out[face] = _faces_cache[digest]
    return out


def render_scene(number: int, request: GenerateRequest, catalog: list[CatalogProduct], blob_root: Path) -> SceneResult:
    """Sample, settle, render and annotate scene ``number`` (runs in a worker process)."""
    from synth.annotate import annotate
    from synth.augment import augmentations
    from synth.render import Placed, SceneRenderer
    from synth.scene import ProductShape, sample_scene
    from synth.views import view_sphere

    rng = np.random.default_rng([request.seed, number])
    shapes = [ProductShape(p.slug, p.shape, p.size_mm, p.brand_region) for p in catalog]
    spec = sample_scene(shapes, rng, request.objects, request.tote_mm, request.duplicates, request.brand_down)
    by_slug = {p.slug: p for p in catalog}
    placed = [
        Placed(
            o.instance,
            by_slug[o.slug].shape,
            by_slug[o.slug].size_mm,
            _faces(by_slug[o.slug], blob_root),
            by_slug[o.slug].brand_region,
            by_slug[o.slug].barcode_region,
            o.T_world_obj,
        )
        for o in spec.objects
    ]
    renderer = SceneRenderer(placed, request.tote_mm, spec.light_rgb, spec.light_intensity)
    views = []
    try:
        for index, cam in enumerate(view_sphere(request.views)):
            frame = renderer.render(cam)
            labels = annotate(renderer, cam, frame.code, [o.instance for o in spec.objects], depth_mm=frame.depth_mm)
            views.append(
                ViewResult(
                    index=index,
                    T_world_cam=cam.T_world_cam.tolist(),
                    intrinsics={
                        "fx": cam.fx,
                        "fy": cam.fy,
                        "cx": cam.cx,
                        "cy": cam.cy,
                        "width": cam.width,
                        "height": cam.height,
                    },
                    colour_png=encode_png(frame.colour),
                    depth_png=encode_png(frame.depth_mm),
                    labels=[
                        (lb.kind, lb.instance, [[list(p) for p in part] for part in lb.parts], lb.visible_fraction)
                        for lb in labels
                    ],
                    augmented=[(name, encode_png(img)) for name, img in augmentations(frame.colour, rng)]
                    if request.augment
                    else [],
                )
            )
    finally:
        renderer.close()
    objects = [(o.slug, o.instance, o.T_world_obj.tolist(), o.brand_facing) for o in spec.objects]
    return SceneResult(number, scene_name(number), request.seed, objects, views)


def write_scene(session: Session, blobs: BlobStore, dataset_id: int, result: SceneResult, user: User) -> int:
    """Write a rendered scene, its views, their augmented children and all labels in one transaction.

    Returns the number of views written. A label whose outline the service refuses is logged and left out;
    the scene itself is never half-written.
    """
    product_ids = dict(session.execute(select(Product.slug, Product.id)).all())
    try:
        scene = create_scene(
            session,
            SceneCreate(
                dataset_id=dataset_id,
                name=result.name,
                environment=Environment.virtual,
                seed=result.seed,
                objects=[
                    SceneObjectIn(product_id=product_ids[s], instance=i, T_world_obj=T, brand_facing=BrandFacing(f))
                    for s, i, T, f in result.objects
                ],
            ),
            commit=False,
        )
        slug_of = {i: s for s, i, _, _ in result.objects}
        written = 0
        base_count = len(result.views)
        for view in result.views:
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
            fields = [
                LabelFields(
                    kind=LabelKind(kind),
                    product_id=product_ids[slug_of[instance]],
                    instance=instance,
                    polygon=polygon,
                    source=LabelSource.synthetic,
                    visible_fraction=round(visible, 4),
                )
                for kind, instance, polygon, visible in view.labels
            ]
            _, problems = add_shared_labels(session, children, fields, user)
            for problem in problems:
                log.warning("%s view %d: a label left out: %s", result.name, view.index, problem.message)
            written += len(children)
        session.commit()
    except BaseException:
        session.rollback()
        raise
    return written


@dataclass(frozen=True)
class GenerateReport:
    dataset_id: int
    scenes_written: int
    scenes_skipped: int
    views_written: int
    seconds: float


def load_catalog(session: Session) -> list[CatalogProduct]:
    rows = session.scalars(select(Product).order_by(Product.id)).all()
    catalog = [
        CatalogProduct(p.slug, p.shape.value, p.size_mm, p.brand_region, p.barcode_region, p.textures)
        for p in rows
        if p.textures
    ]
    if not catalog:
        raise InvalidInput("products", "the catalog has no textured products: run `textpnp synth products demo` first")
    return catalog


def _executor(workers: int) -> Executor:
    # spawn, not fork: every worker makes its own EGL context
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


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
    start = time.perf_counter()
    catalog = load_catalog(session)
    dataset = dataset_by_name(session, request.dataset) or create_dataset(
        session, DatasetCreate(name=request.dataset, kind=DatasetKind.virtual_train)
    )
    done = set(session.scalars(select(Scene.name).where(Scene.dataset_id == dataset.id)))
    todo = [n for n in range(request.scenes) if scene_name(n) not in done]
    written = views = 0
    if progress:
        progress(request.scenes - len(todo), request.scenes, 0)
    for result in _results(todo, request, catalog, blobs.root, executor):
        views += write_scene(session, blobs, dataset.id, result, user)
        written += 1
        if progress:
            progress(request.scenes - len(todo) + written, request.scenes, views)
    return GenerateReport(dataset.id, written, request.scenes - len(todo), views, time.perf_counter() - start)


def _results(
    todo: list[int], request: GenerateRequest, catalog: list[CatalogProduct], blob_root: Path, executor: Executor | None
) -> Iterator[SceneResult]:
    if executor is None and request.workers <= 1:
        from synth.gl import release_contexts

        try:
            for number in todo:
                yield render_scene(number, request, catalog, blob_root)
        finally:
            release_contexts()  # this process goes on (a server, a test run): give back the GL memory
        return
    pool = executor or _executor(request.workers)
    try:
        futures = [pool.submit(render_scene, n, request, catalog, blob_root) for n in todo]
        for future in as_completed(futures):
            yield future.result()
    finally:
        if executor is None:
            pool.shutdown(cancel_futures=True)
