"""Imports of LabelMe folders and COCO files (a folder or a zip): checked whole, outside any transaction, then
written in one transaction, one image in memory at a time.

Every problem is collected with its file and field; if there is any, nothing is written. ``dry_run`` reports what
would be imported. Views already in the dataset (same scene and index) are skipped, so re-runs resume.
"""

from __future__ import annotations

import base64
import binascii
import json
import tempfile
import zipfile
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path, PurePosixPath

from sqlalchemy import select
from sqlalchemy.orm import Session

from labeling.formats.attributes import ReadAttributes
from labeling.formats.coco import read_coco
from labeling.formats.labelme import grouped, read_labelme
from labeling.formats.mapping import LabelMapping, Target
from labeling.formats.problems import Problems
from labeling.geometry import GeometryError, Parts, validate_polygon
from labeling.vocabulary import Environment, LabelKind, LabelSource, LabelStatus
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.db.models import Product, Scene, User, View
from server.images import ImageError, decode_colour
from server.importer import default_intrinsics
from server.schemas.datasets import DatasetCreate
from server.schemas.labels import LabelFields
from server.schemas.scenes import SceneCreate
from server.schemas.views import ViewMeta
from server.services.datasets import create_dataset, dataset_by_name
from server.services.errors import ServiceError
from server.services.labels import add_label
from server.services.scenes import create_scene
from server.services.views import create_view


class ImportProblems(ServiceError):
    """An import found problems and stored nothing; ``problems`` lists each with its file and field."""

    def __init__(self, problems: Problems) -> None:
        super().__init__(f"{len(problems.items)} problem(s), nothing imported:\n{problems.summary()}")
        self.problems = problems


@dataclass
class PlannedLabel:
    target: Target
    instance: int
    parts: Parts
    attributes: ReadAttributes


@dataclass
class PlannedView:
    """A view to import; its image is read again when it is written (``load``), so that an import holds one
    image in memory at a time, not all of them."""

    scene: str
    index: int
    load: Callable[[], bytes]
    width: int
    height: int
    labels: list[PlannedLabel]


@dataclass
class ImportSummary:
    dry_run: bool
    views: int = 0
    skipped_views: int = 0
    labels: Counter[str] = field(default_factory=Counter)
    skipped_labels: Counter[str] = field(default_factory=Counter)

    def lines(self) -> list[str]:
        verb = "would import" if self.dry_run else "imported"
        kinds = ", ".join(f"{n} {k}" for k, n in sorted(self.labels.items())) or "no labels"
        out = [f"{verb} {self.views} view(s) with {kinds}; {self.skipped_views} view(s) already there"]
        if self.skipped_labels:
            out.append(
                "skipped by the mapping: " + ", ".join(f"{n} × {k!r}" for k, n in sorted(self.skipped_labels.items()))
            )
        return out


@contextmanager
def unpacked(path: Path, problems: Problems) -> Iterator[Path | None]:
    """A folder to read: ``path`` itself, or a zip safely extracted to a temporary folder."""
    if path.is_dir() or path.suffix.lower() == ".json":
        yield path
        return
    if not zipfile.is_zipfile(path):
        problems.add(str(path), "is neither a folder, a JSON file nor a zip file")
        yield None
        return
    with tempfile.TemporaryDirectory(prefix="textpnp-import-") as tmp, zipfile.ZipFile(path) as archive:
        for member in archive.namelist():
            pure = PurePosixPath(member)
            if pure.is_absolute() or ".." in pure.parts or ":" in member.split("/")[0]:
                problems.add(f"{path}: {member}", "path escapes the target folder")
        if problems:
            yield None
            return
        archive.extractall(tmp)
        yield Path(tmp)


def _checked_target(
    mapping: LabelMapping, label: str, products: set[str], where: str, problems: Problems, summary: ImportSummary
) -> Target | bool | None:
    """The label's target; None when skipped by the mapping; False after reporting a problem."""
    try:
        target = mapping.resolve(label)
    except KeyError:
        problems.add(where, f"unknown label {label!r}: map it with --mapping FILE or name it kind/product")
        return False
    if target is None:
        summary.skipped_labels[label] += 1
        return None
    if target.product is not None and target.product not in products:
        problems.add(where, f"label {label!r} maps to unknown product {target.product!r}")
        return False
    return target


def _parts(raw: Parts, width: int, height: int, where: str, problems: Problems) -> Parts | None:
    try:
        return validate_polygon([[list(p) for p in part] for part in raw], width, height, "points")
    except GeometryError as exc:
        problems.add(where, exc.message)
        return None


def _image(data: bytes, width: int, height: int, where: str, problems: Problems) -> bool:
    try:
        decoded = decode_colour(data, "image")
    except ImageError as exc:
        problems.add(where, exc.message)
        return False
    if (decoded.width, decoded.height) != (width, height):
        problems.add(where, f"image is {decoded.width} × {decoded.height} but the file says {width} × {height}")
        return False
    return True


def _inline_image(path: Path) -> bytes:
    """A LabelMe file's embedded image (``imageData``), decoded when its view is written."""
    return base64.b64decode(json.loads(path.read_text())["imageData"], validate=True)


def plan_labelme(
    root: Path, root_name: str, mapping: LabelMapping, products: set[str], problems: Problems, summary: ImportSummary
) -> list[PlannedView]:
    """One view per LabelMe file; files in a sub-folder form the scene named after it, the others one scene."""
    files = sorted(root.rglob("*.json")) if root.is_dir() else [root]
    if not files:
        problems.add(str(root), "holds no LabelMe .json files")
    indices: Counter[str] = Counter()
    planned: list[PlannedView] = []
    for path in files:
        doc = read_labelme(path, problems)
        if doc is None:
            continue
        scene = root_name if path.parent == root else path.parent.name
        load: Callable[[], bytes]
        if doc.image_data:
            try:
                image = base64.b64decode(doc.image_data, validate=True)
            except (binascii.Error, ValueError):
                problems.add(f"{path}: imageData", "is not valid base64")
                continue
            load = partial(_inline_image, path)
        elif doc.image_path is not None and doc.image_path.is_file():
            image = doc.image_path.read_bytes()
            load = doc.image_path.read_bytes
        else:
            problems.add(f"{path}: imagePath", f"image {doc.image_path} not found (and no imageData)")
            continue
        if not _image(image, doc.width, doc.height, f"{path}: imageWidth/imageHeight", problems):
            continue
        labels: list[PlannedLabel] = []
        for label, group, shapes in grouped(doc.shapes):
            target = _checked_target(mapping, label, products, f"{shapes[0].field}.label", problems, summary)
            if not target:
                continue
            parts = [
                p for s in shapes if (p := _parts([s.points], doc.width, doc.height, f"{s.field}.points", problems))
            ]
            if len(parts) == len(shapes) and isinstance(target, Target):
                labels.append(PlannedLabel(target, group or 0, [part[0] for part in parts], shapes[0].attributes))
        planned.append(PlannedView(scene, indices[scene], load, doc.width, doc.height, labels))
        indices[scene] += 1
    return planned


def plan_coco(
    path: Path,
    images_dir: Path | None,
    mapping: LabelMapping,
    products: set[str],
    problems: Problems,
    summary: ImportSummary,
) -> list[PlannedView]:
    json_path = path if path.is_file() else next(iter(sorted(path.rglob("*.json"))), path)
    doc = read_coco(json_path, problems)
    if doc is None:
        return []
    base = images_dir or json_path.parent
    planned: dict[int, PlannedView] = {}
    indices: Counter[str] = Counter()
    for image in doc.images:
        file = base / image.file_name
        if not file.is_file():
            problems.add(f"{json_path}: images[id={image.id}].file_name", f"{file} not found")
            continue
        data = file.read_bytes()
        if not _image(data, image.width, image.height, f"{json_path}: images[id={image.id}]", problems):
            continue
        scene = PurePosixPath(image.file_name).parent.name or json_path.stem
        planned[image.id] = PlannedView(scene, indices[scene], file.read_bytes, image.width, image.height, [])
        indices[scene] += 1
    for n, ann in enumerate(doc.annotations):
        view = planned.get(ann.image_id)
        if view is None:
            continue
        target = _checked_target(mapping, ann.category, products, f"{ann.field}.category_id", problems, summary)
        if not target or not isinstance(target, Target):
            continue
        parts = _parts(ann.parts, view.width, view.height, f"{ann.field}.segmentation", problems)
        if parts:
            instance = ann.instance if isinstance(ann.instance, int) else n + 1
            view.labels.append(PlannedLabel(target, instance, parts, ann.attributes))
    return list(planned.values())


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
) -> ImportSummary:
    """Import ``path`` (LabelMe folder/zip or COCO file/zip) into ``dataset_name``; all or nothing."""
    problems = Problems()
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
            _write(session, blobs, todo, dataset_id, dataset_name, scenes, product_ids, user, status, kind, environment)
    return summary


def _write(
    session: Session,
    blobs: BlobStore,
    todo: list[PlannedView],
    dataset_id: int | None,
    dataset_name: str,
    scenes: dict[str, int],
    product_ids: dict[str, int],
    user: User,
    status: LabelStatus,
    kind: DatasetKind,
    environment: Environment,
) -> None:
    """Write the planned views and their labels in one transaction: all or nothing."""
    try:
        if dataset_id is None:
            dataset_id = create_dataset(session, DatasetCreate(name=dataset_name, kind=kind), commit=False).id
        for view in todo:
            if view.scene not in scenes:
                scene = create_scene(
                    session, SceneCreate(dataset_id=dataset_id, name=view.scene, environment=environment), commit=False
                )
                scenes[view.scene] = scene.id
            meta = ViewMeta(
                scene_id=scenes[view.scene], index=view.index, intrinsics=default_intrinsics(view.width, view.height)
            )
            row = create_view(session, blobs, meta, view.load(), commit=False)
            for label in view.labels:
                fields = LabelFields(
                    kind=LabelKind(label.target.kind),
                    product_id=product_ids.get(label.target.product) if label.target.product else None,
                    instance=label.instance,
                    polygon=[[list(p) for p in part] for part in label.parts],
                    source=LabelSource.imported,
                    status=status,
                    visible_fraction=label.attributes.visible_fraction,
                    reading_deg=label.attributes.reading_deg if label.target.kind == "brandname" else None,
                )
                add_label(session, row, fields, user)
        session.commit()
    except BaseException:
        session.rollback()
        raise
