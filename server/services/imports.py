"""Imports of LabelMe folders and COCO files (a folder or a zip): checked whole, outside any transaction, then
written in short transactions of at most ``WRITE_BATCH`` views of one scene, one image in memory at a time.

Every problem is collected with its file and field; if there is any, nothing is written. ``dry_run`` reports what
would be imported. Views already in the dataset (same scene and index) are skipped, so re-runs resume: a write
that fails part-way (a full disk, a killed process) keeps the batches written before it, each whole, and the same
command continues where it stopped. Image files named by the annotations (LabelMe ``imagePath``, COCO
``file_name``) must lie inside the imported folder (or ``images_dir``); zips are extracted within the limits of
:mod:`server.services.archives`.
"""

from __future__ import annotations

import tempfile
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from labeling.formats.mapping import LabelMapping
from labeling.formats.problems import Problems
from labeling.vocabulary import Environment, LabelKind, LabelSource, LabelStatus
from server.batches import runs
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.db.models import Product, Scene, User, View
from server.importer import default_intrinsics
from server.schemas.datasets import DatasetCreate
from server.schemas.labels import LabelFields
from server.schemas.names import check_name
from server.schemas.scenes import SceneCreate
from server.schemas.views import ViewMeta
from server.services.archives import ArchiveLimits, extract_archive
from server.services.datasets import create_dataset, dataset_by_name
from server.services.errors import ServiceError
from server.services.import_plan import ImportSummary, PlannedView, plan_coco, plan_labelme
from server.services.labels import add_label
from server.services.scenes import create_scene
from server.services.views import create_view

WRITE_BATCH = 32  # views per transaction: short enough that other writers do not wait past their busy timeout

Progress = Callable[[int, int, str], None]


class ImportProblems(ServiceError):
    """An import found problems and stored nothing; ``problems`` lists each with its file and field."""

    def __init__(self, problems: Problems) -> None:
        super().__init__(f"{len(problems.items)} problem(s), nothing imported:\n{problems.summary()}")
        self.problems = problems


@contextmanager
def unpacked(path: Path, problems: Problems) -> Iterator[Path | None]:
    """A folder to read: ``path`` itself, or a zip extracted within the archive limits to a temporary folder."""
    if path.is_dir() or path.suffix.lower() == ".json":
        yield path
        return
    if not zipfile.is_zipfile(path):
        problems.add(str(path), "is neither a folder, a JSON file nor a zip file")
        yield None
        return
    with tempfile.TemporaryDirectory(prefix="textpnp-import-") as tmp:
        if not extract_archive(path, Path(tmp), ArchiveLimits.from_settings(), problems):
            yield None
            return
        yield Path(tmp)


def import_dataset(
    session: Session,
    blobs: BlobStore,
    fmt: str,
    path: Path,
    dataset_name: str,
    user: User,
    *,
    mapping: LabelMapping | None = None,
    images_dir: Path | None = None,
    dry_run: bool = False,
    status: LabelStatus = LabelStatus.accepted,
    kind: DatasetKind = DatasetKind.other,
    environment: Environment = Environment.real,
    progress: Progress | None = None,
) -> ImportSummary:
    """Import ``path`` (LabelMe folder/zip or COCO file/zip) into ``dataset_name``.

    Nothing is written unless every file checks out; then the views are written ``WRITE_BATCH`` at a time, each
    batch one transaction, with ``progress(done, total, scene)`` after each.
    """
    problems = Problems()
    try:
        check_name(dataset_name)
    except ValueError as exc:
        problems.add("dataset", f"name {dataset_name!r}: {exc}")
        raise ImportProblems(problems) from None
    summary = ImportSummary(dry_run=dry_run)
    products = set(session.scalars(select(Product.slug)))
    product_ids = dict(session.execute(select(Product.slug, Product.id)).all())
    dataset = dataset_by_name(session, dataset_name)
    dataset_id = dataset.id if dataset is not None else None
    scenes: dict[str, int] = {}
    if dataset is not None:
        scenes = dict(session.execute(select(Scene.name, Scene.id).where(Scene.dataset_id == dataset.id)).all())
    existing = (
        set(session.execute(select(View.scene_id, View.index).where(View.scene_id.in_(scenes.values()))).all())
        if scenes
        else set()
    )
    # Checking every file and image takes long: not inside a transaction (on SQLite a write session holds the
    # write lock from its first statement, and other writers would wait on it).
    session.rollback()
    with unpacked(path, problems) as root:
        if root is None:
            raise ImportProblems(problems)
        if fmt == "labelme":
            root_name = path.stem if path.is_file() else path.name
            planned = plan_labelme(root, root_name, mapping or LabelMapping({}), products, problems, summary)
        else:
            planned = plan_coco(root, images_dir, mapping or LabelMapping({}), products, problems, summary)
        if problems:
            raise ImportProblems(problems)
        todo = [v for v in planned if (scenes.get(v.scene), v.index) not in existing]
        summary.skipped_views = len(planned) - len(todo)
        summary.views = len(todo)
        for view in todo:
            summary.labels.update(label.target.kind for label in view.labels)
        if not dry_run:
            target = _Target(dataset_id, dataset_name, kind, environment, scenes, product_ids, user, status)
            done = 0
            for batch in runs(todo, lambda view: view.scene, WRITE_BATCH):
                _write_batch(session, blobs, batch, target)
                done += len(batch)
                if progress:
                    progress(done, len(todo), batch[0].scene)
    return summary


@dataclass
class _Target:
    """Where the planned views go; ``dataset_id`` and ``scenes`` fill in as the first batches create them."""

    dataset_id: int | None
    dataset_name: str
    kind: DatasetKind
    environment: Environment
    scenes: dict[str, int]
    product_ids: dict[str, int]
    user: User
    status: LabelStatus


def _write_batch(session: Session, blobs: BlobStore, batch: list[PlannedView], target: _Target) -> None:
    """Write one batch of views (of one scene) and their labels in one transaction: all of it or none."""
    try:
        if target.dataset_id is None:
            created = DatasetCreate(name=target.dataset_name, kind=target.kind)
            target.dataset_id = create_dataset(session, created, commit=False).id
        name = batch[0].scene
        if name not in target.scenes:
            scene = create_scene(
                session,
                SceneCreate(dataset_id=target.dataset_id, name=name, environment=target.environment),
                commit=False,
            )
            target.scenes[name] = scene.id
        for view in batch:
            meta = ViewMeta(
                scene_id=target.scenes[name], index=view.index, intrinsics=default_intrinsics(view.width, view.height)
            )
            row = create_view(session, blobs, meta, view.load(), commit=False)
            for label in view.labels:
                fields = LabelFields(
                    kind=LabelKind(label.target.kind),
                    product_id=target.product_ids.get(label.target.product) if label.target.product else None,
                    instance=label.instance,
                    polygon=[[list(p) for p in part] for part in label.parts],
                    source=LabelSource.imported,
                    status=target.status,
                    visible_fraction=label.attributes.visible_fraction,
                    reading_deg=label.attributes.reading_deg if label.target.kind == "brandname" else None,
                )
                add_label(session, row, fields, target.user)
        session.commit()
    except BaseException:
        session.rollback()  # the import stops here; earlier batches stay, and a re-run continues after them
        raise
