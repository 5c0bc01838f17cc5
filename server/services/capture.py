"""Capture sessions written into the catalog: a scene's views from ``capture.session``, each view in its own short
transaction, so that a crash or Ctrl-C loses at most the view being taken and the next run takes only the views
not stored yet.

Simulated sessions (the default: no hardware here) capture a synth scene settled in the tote; their views carry
synth's automatic labels, stored as drafts (source synthetic) for review, like a generated scene's.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from capture.cell import Cell
from capture.hardware import Arm, Camera
from capture.plan import DEFAULT_RADIUS_MM, plan_views
from capture.session import DEFAULT_RETRIES, CapturedView, Confirm, SessionReport, ViewSink, record_session
from capture.sim import SimArm, SimCamera, SimScene, synth_scene
from labeling.records import ObjectRecord
from labeling.vocabulary import Environment, LabelStatus, ViewStatus
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.db.models import Product, Scene, User, View
from server.schemas.datasets import DatasetCreate
from server.schemas.names import check_name
from server.schemas.scenes import SceneCreate
from server.schemas.views import Intrinsics, ViewMeta
from server.services.datasets import create_dataset, dataset_by_name
from server.services.errors import Conflict, InvalidInput
from server.services.labels import add_labels
from server.services.scenes import create_scene
from server.services.synthetic import load_catalog, scene_objects, synthetic_label_fields
from server.services.views import create_view

log = logging.getLogger(__name__)
MISSING_REASON_MAX = 500  # the column's length
SEED_MAX = 2**31 - 1  # the scene's seed column; synth's generator takes no negative seed


@dataclass(frozen=True)
class SimCaptureRequest:
    """A simulated session: scene ``scene`` of dataset ``dataset`` (created when missing, kind virtual train),
    ``objects`` products settled by synth from ``seed``; the arm's actual pose off the commanded one by
    ``pose_noise_mm`` / ``pose_noise_deg`` (σ per axis); ``drop_rate`` of the frames dropped; ``retries`` extra tries
    per view; ``protective_stop_on_moves``: arm move numbers (0-based) that end in a protective stop;
    ``radius_mm``: the views' stand-off."""

    dataset: str
    scene: str
    seed: int = 0
    objects: int = 3
    drop_rate: float = 0.0
    retries: int = DEFAULT_RETRIES
    pose_noise_mm: float = 0.5
    pose_noise_deg: float = 0.1
    protective_stop_on_moves: frozenset[int] = frozenset()
    radius_mm: float = DEFAULT_RADIUS_MM


@dataclass(frozen=True, kw_only=True)
class CaptureReport(SessionReport):
    """:class:`~capture.session.SessionReport` with the dataset and scene the views went to (ids on the server
    that stored them: the embedded catalog or the remote one); ``seconds`` counts the setup too."""

    dataset_id: int
    scene_id: int


@dataclass(frozen=True)
class RealCaptureRequest:
    """A session on the real cell: scene ``scene`` of dataset ``dataset`` (created when missing, kind real train;
    an existing scene must be a real one), ``retries`` extra tries per view, the views' stand-off ``radius_mm``."""

    dataset: str
    scene: str
    retries: int = DEFAULT_RETRIES
    radius_mm: float = DEFAULT_RADIUS_MM


class CatalogSink:
    """A :class:`~capture.session.ViewSink` into the embedded catalog: each view in its own transaction."""

    def __init__(
        self, session: Session, blobs: BlobStore, scene_id: int, product_of: dict[int, int], user: User
    ) -> None:
        self.session, self.blobs, self.scene_id, self.product_of, self.user = session, blobs, scene_id, product_of, user

    def write(self, view: CapturedView) -> int:
        return write_view(self.session, self.blobs, self.scene_id, view, self.product_of, self.user)


def check_names(request: SimCaptureRequest | RealCaptureRequest) -> None:
    """Refuse a dataset or scene name that is no safe name (``InvalidInput`` naming the field)."""
    for field, value in (("dataset", request.dataset), ("scene", request.scene)):
        try:
            check_name(value)
        except ValueError as exc:
            raise InvalidInput(field, str(exc)) from None
    if request.retries < 0:
        raise InvalidInput("retries", f"must be at least 0, got {request.retries}")
    if not request.radius_mm > 0:
        raise InvalidInput("radius_mm", f"must be positive, got {request.radius_mm:g}")


def check_sim_request(request: SimCaptureRequest) -> None:
    """Refuse a simulated capture request before anything is opened or stored (names, seed, counts, rates)."""
    check_names(request)
    if not 0 <= request.seed <= SEED_MAX:
        raise InvalidInput("seed", f"must be in [0, {SEED_MAX}], got {request.seed}")
    if any(move < 0 for move in request.protective_stop_on_moves):
        raise InvalidInput("protective_stop_on_moves", "arm moves count from 0")
    if request.objects < 1:
        raise InvalidInput("objects", f"must be at least 1, got {request.objects}")
    if not 0.0 <= request.drop_rate < 1.0:
        raise InvalidInput("drop_rate", f"is a probability in [0, 1), got {request.drop_rate:g}")
    if request.pose_noise_mm < 0 or request.pose_noise_deg < 0:
        raise InvalidInput("pose_noise_mm", "pose noise must not be negative")


def _scene_row(
    session: Session, dataset_id: int, request: SimCaptureRequest, objects: tuple[ObjectRecord, ...], seed: int
) -> Scene:
    """The stored scene, created with its objects in a transaction of its own when the run is its first."""
    product_ids = dict(session.execute(select(Product.slug, Product.id)).all())
    scene = session.scalar(select(Scene).where(Scene.dataset_id == dataset_id, Scene.name == request.scene))
    if scene is not None:
        stored = sorted((o.instance, o.product_id) for o in scene.objects)
        if stored != sorted((o.instance, product_ids[o.product]) for o in objects):
            raise Conflict(
                f"scene {request.scene!r} holds other objects than seed {seed} settles now (the catalog changed?)",
                field="scene",
            )
        return scene
    return create_scene(
        session,
        SceneCreate(
            dataset_id=dataset_id,
            name=request.scene,
            environment=Environment.virtual,
            seed=seed,
            objects=scene_objects(objects, product_ids),
        ),
    )


def write_view(
    session: Session, blobs: BlobStore, scene_id: int, record: CapturedView, product_of: dict[int, int], user: User
) -> int:
    """Store one captured view (a ``missing`` row when it has no images) and its draft labels, and commit.

    Returns the number of labels the label checks refused (each logged)."""
    i = record.intrinsics
    size = (int(i["width"]), int(i["height"]))
    meta = ViewMeta(
        scene_id=scene_id,
        index=record.index,
        status=ViewStatus.missing if record.missing else ViewStatus.ok,
        intrinsics=Intrinsics(fx=i["fx"], fy=i["fy"], cx=i["cx"], cy=i["cy"], width=size[0], height=size[1]),
        T_world_cam=record.T_world_cam,
        missing_reason=(record.reason or "")[:MISSING_REASON_MAX] if record.missing else None,
    )
    problems: list[InvalidInput] = []
    try:
        if record.missing:
            row = create_view(session, blobs, meta, None, None, commit=False)
        else:
            row = create_view(
                session, blobs, meta, record.colour_png, record.depth_png, commit=False, encoded_size=size
            )
            fields = synthetic_label_fields(record.labels, product_of, LabelStatus.draft)
            _, problems = add_labels(session, row, fields, user)
        session.commit()
    except BaseException:
        session.rollback()
        raise
    for problem in problems:
        log.warning("view %d: a label left out: %s", record.index, problem.message)
    return len(problems)


def _sim_cell(
    request: SimCaptureRequest, cell: Cell, seed: int, done: int, sim_scene: SimScene
) -> tuple[SimArm, SimCamera]:
    rng = np.random.default_rng([seed, done])
    arm = SimArm(cell.home_joints, rng, request.pose_noise_mm, request.pose_noise_deg, request.protective_stop_on_moves)
    return arm, SimCamera(sim_scene, arm, cell, rng, drop_rate=request.drop_rate)


def run_sim(
    request: SimCaptureRequest,
    cell: Cell,
    seed: int,
    done: set[int],
    sim_scene: SimScene,
    sink: ViewSink,
    confirm: Confirm | None,
    progress: Callable[[int, int], None] | None,
) -> SessionReport:
    """One simulated session over the plan into ``sink``, skipping the view indices in ``done``; the renderer's
    GL memory is given back afterwards."""
    arm, camera = _sim_cell(request, cell, seed, len(done), sim_scene)
    try:
        return record_session(
            plan_views(cell, request.radius_mm),
            arm,
            camera,
            sink,
            skip=done,
            retries=request.retries,
            confirm=confirm,
            labeller=camera.auto_labels,
            progress=progress,
        )
    finally:
        from synth.gl import release_contexts

        camera.close()
        release_contexts()  # this process may go on (a server, a test run): give back the GL memory


def capture_report(report: SessionReport, dataset_id: int, scene_id: int, start: float) -> CaptureReport:
    """The session's report with where it was stored and its seconds since ``start`` (``time.perf_counter``)."""
    fields = {f.name: getattr(report, f.name) for f in dataclasses.fields(SessionReport)}
    fields["seconds"] = time.perf_counter() - start
    return CaptureReport(**fields, dataset_id=dataset_id, scene_id=scene_id)


def capture_sim_scene(
    session: Session,
    blobs: BlobStore,
    request: SimCaptureRequest,
    user: User,
    *,
    confirm: Confirm | None = None,
    progress: Callable[[int, int], None] | None = None,
    cell: Cell | None = None,
) -> CaptureReport:
    """Capture (or complete) one simulated scene of 31 views into the catalog.

    Views already stored for the scene are skipped, not captured again. ``confirm(reason)`` is asked at a protective
    stop (None: the session stops there). ``progress(stored, total)`` is called once before the first view and after
    each view is stored. ``cell``: the simulated cell (default :class:`~capture.cell.Cell`; a hand-eye calibration
    sets its ``T_flange_cam``).
    """
    check_sim_request(request)
    start = time.perf_counter()
    cell = cell or Cell()
    catalog = load_catalog(session, blobs)
    if request.objects > len(catalog):
        raise InvalidInput("objects", f"{request.objects} distinct products asked, the catalog has {len(catalog)}")
    dataset = dataset_by_name(session, request.dataset) or create_dataset(
        session, DatasetCreate(name=request.dataset, kind=DatasetKind.virtual_train), commit=False
    )
    existing = session.scalar(select(Scene).where(Scene.dataset_id == dataset.id, Scene.name == request.scene))
    seed = request.seed
    if existing is not None:
        if existing.seed is None or existing.environment is not Environment.virtual:
            raise InvalidInput("scene", f"scene {request.scene!r} exists and is no simulated capture")
        if existing.seed != request.seed:
            log.warning("scene %s was started with seed %d: resuming with it", request.scene, existing.seed)
        seed = existing.seed
    sim_scene, objects = synth_scene(catalog, seed, request.objects, cell.tote_size_mm)
    scene = _scene_row(session, dataset.id, request, objects, seed)
    dataset_id, scene_id = dataset.id, scene.id
    product_of = {o.instance: p for o in objects if (p := _product_id(session, o.product)) is not None}
    done = set(session.scalars(select(View.index).where(View.scene_id == scene_id)))
    # end the reading transaction before the arm moves: on SQLite it would hold the write lock all session long
    session.commit()
    sink = CatalogSink(session, blobs, scene_id, product_of, user)
    report = run_sim(request, cell, seed, done, sim_scene, sink, confirm, progress)
    return capture_report(report, dataset_id, scene_id, start)


def capture_real_scene(
    session: Session,
    blobs: BlobStore,
    request: RealCaptureRequest,
    user: User,
    arm: Arm,
    camera: Camera,
    cell: Cell,
    *,
    confirm: Confirm | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> CaptureReport:
    """Capture (or complete) one scene on the real cell (``arm``, ``camera``: see :mod:`capture.backends`) into
    the catalog: a real scene with no objects yet (annotators name them), its views without labels."""
    check_names(request)
    start = time.perf_counter()
    dataset = dataset_by_name(session, request.dataset) or create_dataset(
        session, DatasetCreate(name=request.dataset, kind=DatasetKind.real_train), commit=False
    )
    scene = session.scalar(select(Scene).where(Scene.dataset_id == dataset.id, Scene.name == request.scene))
    if scene is None:
        scene = create_scene(
            session,
            SceneCreate(dataset_id=dataset.id, name=request.scene, environment=Environment.real, objects=[]),
        )
    elif scene.environment is not Environment.real:
        raise InvalidInput("scene", f"scene {request.scene!r} exists and is no real capture")
    dataset_id, scene_id = dataset.id, scene.id
    done = set(session.scalars(select(View.index).where(View.scene_id == scene_id)))
    session.commit()
    sink = CatalogSink(session, blobs, scene_id, {}, user)
    report = run_real(request, cell, arm, camera, sink, done, confirm, progress)
    return capture_report(report, dataset_id, scene_id, start)


def run_real(
    request: RealCaptureRequest,
    cell: Cell,
    arm: Arm,
    camera: Camera,
    sink: ViewSink,
    done: set[int],
    confirm: Confirm | None,
    progress: Callable[[int, int], None] | None,
) -> SessionReport:
    """One session of the real cell over the plan into ``sink``, skipping the view indices in ``done``."""
    return record_session(
        plan_views(cell, request.radius_mm),
        arm,
        camera,
        sink,
        skip=done,
        retries=request.retries,
        confirm=confirm,
        progress=progress,
    )


def _product_id(session: Session, slug: str) -> int | None:
    return session.scalar(select(Product.id).where(Product.slug == slug))


def missing_reasons(session: Session, scene_id: int) -> dict[int, str]:
    """The stored missing views of a scene: index → the reason the session recorded."""
    rows = session.execute(
        select(View.index, View.missing_reason).where(View.scene_id == scene_id, View.status == ViewStatus.missing)
    ).all()
    return {index: reason or "" for index, reason in rows}
