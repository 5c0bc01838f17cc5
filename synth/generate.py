"""Generating virtual scenes: sampled, settled, rendered and annotated in worker processes, yielded as records.

A scene's random generator is seeded by (seed, scene number), so a run is deterministic whatever the number
of workers and the order scenes finish in. This module stores nothing: ``server.services.synthetic`` writes the
records it yields into the catalog, one scene per transaction, and skips the scenes already there (resume).
"""

from __future__ import annotations

import logging
import multiprocessing
from collections import deque
from collections.abc import Generator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

import numpy as np
from PIL import Image

from labeling.png import encode_png
from labeling.records import LabelRecord, ObjectRecord
from labeling.vocabulary import BrandFacing, LabelKind

log = logging.getLogger(__name__)
AUGMENTATIONS_PER_VIEW = 4


@dataclass(frozen=True)
class GenerateRequest:
    """What to generate: ``scenes`` scenes of ``views`` views with ``objects`` objects each, into ``dataset``.

    ``brand_down`` is the probability that an object lands brand down; ``one_product`` makes every object of a
    scene a copy of one product; ``tote_mm`` is the tote's inner length, width and height (mm); ``workers`` is the
    number of rendering processes when no executor is given. ``camera`` is ``"sphere"`` (``views`` poses on the
    view sphere, the training sets) or ``"overhead"`` (one view from the robot's camera straight above the tote,
    the benchmark's; ``views`` must then be 1).
    """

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
    one_product: bool = False
    camera: str = "sphere"


@dataclass(frozen=True)
class CatalogProduct:
    """A product as the renderer needs it: shape, size (mm), regions in face texture coordinates, and the image
    file of each face texture (readable by every worker: the blob store's path on shared storage)."""

    slug: str
    shape: str
    size_mm: dict[str, float]
    brand_region: dict[str, Any] | None
    barcode_region: dict[str, Any] | None
    texture_files: dict[str, str]


@dataclass(frozen=True)
class ViewRecord:
    """A rendered view: its index on the view sphere, ``T_world_cam`` (mm), the pinhole intrinsics (fx, fy, cx, cy,
    width, height in px), the encoded colour PNG and 16-bit depth PNG (mm), its automatic labels, and its
    augmented copies (augmentation name, colour PNG) that share its depth and labels."""

    index: int
    T_world_cam: list[list[float]]
    intrinsics: dict[str, float]
    colour_png: bytes
    depth_png: bytes
    labels: tuple[LabelRecord, ...]
    augmented: tuple[tuple[str, bytes], ...] = ()


@dataclass(frozen=True)
class SceneRecord:
    """A generated scene: its number and name within the run, the run's seed, its objects and its views."""

    number: int
    name: str
    seed: int
    objects: tuple[ObjectRecord, ...]
    views: tuple[ViewRecord, ...]


def scene_name(number: int) -> str:
    return f"scene-{number:05d}"


_faces_cache: dict[str, Image.Image] = {}


def _faces(product: CatalogProduct) -> dict[str, Image.Image]:
    out = {}
    for face, file in product.texture_files.items():
        if file not in _faces_cache:
            with Image.open(file) as image:
                _faces_cache[file] = image.convert("RGB")
        out[face] = _faces_cache[file]
    return out


def render_scene(number: int, request: GenerateRequest, catalog: list[CatalogProduct]) -> SceneRecord:
    """Sample, settle, render and annotate scene ``number`` (runs in a worker process)."""
    from synth.annotate import annotate
    from synth.augment import augmentations
    from synth.render import Placed, SceneRenderer
    from synth.scene import ProductShape, sample_scene
    from synth.views import overhead_camera, view_sphere

    rng = np.random.default_rng([request.seed, number])
    shapes = [ProductShape(p.slug, p.shape, p.size_mm, p.brand_region) for p in catalog]
    spec = sample_scene(
        shapes, rng, request.objects, request.tote_mm, request.duplicates, request.brand_down, request.one_product
    )
    by_slug = {p.slug: p for p in catalog}
    placed = [
        Placed(
            o.instance,
            by_slug[o.slug].shape,
            by_slug[o.slug].size_mm,
            _faces(by_slug[o.slug]),
            by_slug[o.slug].brand_region,
            by_slug[o.slug].barcode_region,
            o.T_world_obj,
        )
        for o in spec.objects
    ]
    renderer = SceneRenderer(placed, request.tote_mm, spec.light_rgb, spec.light_intensity)
    views = []
    try:
        cameras = [overhead_camera(request.tote_mm)] if request.camera == "overhead" else view_sphere(request.views)
        for index, cam in enumerate(cameras):
            frame = renderer.render(cam)
            labels = annotate(renderer, cam, frame.code, [o.instance for o in spec.objects], depth_mm=frame.depth_mm)
            views.append(
                ViewRecord(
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
                    labels=tuple(
                        LabelRecord(LabelKind(lb.kind), lb.instance, lb.parts, lb.visible_fraction, lb.reading_deg)
                        for lb in labels
                    ),
                    augmented=tuple((name, encode_png(img)) for name, img in augmentations(frame.colour, rng))
                    if request.augment
                    else (),
                )
            )
    finally:
        renderer.close()
    objects = tuple(
        ObjectRecord(o.slug, o.instance, o.T_world_obj.tolist(), BrandFacing(o.brand_facing)) for o in spec.objects
    )
    return SceneRecord(number, scene_name(number), request.seed, objects, tuple(views))


def _executor(workers: int) -> Executor:
    # spawn, not fork: every worker makes its own EGL context
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))


def render_scenes(
    numbers: list[int], request: GenerateRequest, catalog: list[CatalogProduct], executor: Executor | None = None
) -> Generator[SceneRecord, None, None]:
    """Render the scenes ``numbers`` and yield each as it is finished (in completion order, not number order).

    ``executor`` (any ``concurrent.futures`` Executor, e.g. a Dask cluster's) runs the rendering; without one, a
    process pool of ``request.workers`` processes, or this process itself for one worker.
    """
    if executor is None and request.workers <= 1:
        from synth.gl import release_contexts

        try:
            for number in numbers:
                yield render_scene(number, request, catalog)
        finally:
            release_contexts()  # this process goes on (a server, a test run): give back the GL memory
        return
    pool = executor or _executor(request.workers)
    try:
        futures = [pool.submit(render_scene, n, request, catalog) for n in numbers]
        for future in as_completed(futures):
            yield future.result()
    finally:
        if executor is None:
            pool.shutdown(cancel_futures=True)


def render_scenes_in_order(
    numbers: list[int], request: GenerateRequest, catalog: list[CatalogProduct], ahead: int | None = None
) -> Generator[SceneRecord, None, None]:
    """Render the scenes ``numbers`` and yield them in that order, for a consumer whose choices depend on the order
    (the benchmark's scene selector) and that may stop early.

    With ``request.workers`` > 1 a process pool renders up to ``ahead`` scenes (default 2 × workers) beyond the one
    yielded, so at most that many renders are wasted when the consumer stops; closing the generator cancels those
    not started and waits for those rendering.
    One worker renders in this process, one scene at a time (:func:`render_scenes`).
    """
    if request.workers <= 1:
        yield from render_scenes(numbers, request, catalog)
        return
    window = ahead if ahead is not None else 2 * request.workers
    if window < 1:
        raise ValueError(f"ahead: at least 1 scene, got {window}")
    pool = _executor(request.workers)
    todo = iter(numbers)
    pending: deque[Future[SceneRecord]] = deque()
    try:
        for number in todo:
            pending.append(pool.submit(render_scene, number, request, catalog))
            if len(pending) >= window:
                break
        while pending:
            record = pending.popleft().result()
            for number in todo:  # one more in flight for the one taken
                pending.append(pool.submit(render_scene, number, request, catalog))
                break
            yield record
    finally:
        pool.shutdown(cancel_futures=True)
