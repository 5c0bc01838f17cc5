"""Import a folder of colour images (with optional ``*_depth.png`` beside them) as views of a dataset.

Layout: either ``DIR/*.png|jpg`` (one scene named after the folder) or ``DIR/<scene>/*.png|jpg`` (one scene per
sub-folder). An optional ``intrinsics.json`` (``{"fx", "fy", "cx", "cy"}`` in px) in a scene folder or in DIR
applies to its images; without one, SR300-like intrinsics scaled to the image width are assumed.
Every image (and depth image, and intrinsics file) is checked first, outside any transaction: a bad file stops the
import and nothing is stored. The views are then written in short transactions of at most ``WRITE_BATCH`` views of
one scene (so an API server on the same SQLite file is not kept waiting); re-running skips views already there, so
an import interrupted while writing continues where it stopped.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from labeling.vocabulary import Environment
from server.batches import runs
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.db.models import Scene, View
from server.images import ImageError, decode_colour, decode_depth
from server.schemas.datasets import DatasetCreate
from server.schemas.names import check_name
from server.schemas.scenes import SceneCreate
from server.schemas.views import Intrinsics, ViewMeta
from server.services.datasets import create_dataset, dataset_by_name
from server.services.errors import InvalidInput, ServiceError
from server.services.scenes import create_scene
from server.services.views import create_view

COLOUR_SUFFIXES = (".png", ".jpg", ".jpeg")
DEPTH_SUFFIX = "_depth.png"
SR300_FX_AT_640 = 615.0
WRITE_BATCH = 32  # views per transaction: short enough that other writers do not wait past their busy timeout

Progress = Callable[[int, int, str], None]


@dataclass(frozen=True)
class ImportReport:
    dataset_id: int
    scenes: int
    views_created: int
    views_skipped: int


class ImportFailed(ServiceError):
    """An import stopped at ``path`` because of ``cause``; nothing was stored."""

    def __init__(self, path: Path, cause: str) -> None:
        super().__init__(f"{path}: {cause}")
        self.path = path


def _colour_files(folder: Path) -> list[Path]:
    return sorted(
        p
        for p in folder.iterdir()
        if p.is_file() and p.suffix.lower() in COLOUR_SUFFIXES and not p.name.endswith(DEPTH_SUFFIX)
    )


def _scene_folders(root: Path) -> list[Path]:
    if not root.is_dir():
        raise ImportFailed(root, "is not a folder")
    subfolders = sorted(p for p in root.iterdir() if p.is_dir() and _colour_files(p))
    if subfolders:
        return subfolders
    if _colour_files(root):
        return [root]
    raise ImportFailed(root, "holds no PNG or JPEG images (nor sub-folders with any)")


def _intrinsics(folder: Path, root: Path) -> dict[str, float] | None:
    for candidate in (folder / "intrinsics.json", root / "intrinsics.json"):
        if candidate.is_file():
            try:
                data = json.loads(candidate.read_text())
                return Intrinsics.model_validate(data).model_dump(exclude_none=True)
            except (json.JSONDecodeError, ValueError) as exc:
                raise ImportFailed(candidate, f"not valid intrinsics ({exc})") from None
    return None


def default_intrinsics(width: int, height: int) -> Intrinsics:
    """SR300-like pinhole intrinsics (fx = fy ≈ 615 px at 640 px width), principal point at the centre."""
    f = SR300_FX_AT_640 * width / 640.0
    return Intrinsics(fx=f, fy=f, cx=width / 2.0, cy=height / 2.0, width=width, height=height)


def import_views(
    session: Session,
    blobs: BlobStore,
    root: Path,
    dataset_name: str,
    *,
    kind: DatasetKind = DatasetKind.other,
    environment: Environment = Environment.real,
    progress: Progress | None = None,
) -> ImportReport:
    """Import the images under ``root`` into dataset ``dataset_name`` (created when missing).

    ``progress(done, total, file name)`` is called while checking (first pass) and while writing (second pass).
    """
    folders = _scene_folders(root)
    for folder in folders:
        try:
            check_name(folder.name)
        except ValueError as exc:
            raise ImportFailed(folder, f"scene name {folder.name!r}: {exc}") from None
    dataset = dataset_by_name(session, dataset_name)
    scene_ids: dict[str, int] = {}
    existing: set[tuple[int, int]] = set()
    if dataset is not None:
        scene_ids = dict(session.execute(select(Scene.name, Scene.id).where(Scene.dataset_id == dataset.id)).all())
        if scene_ids:
            rows = session.execute(select(View.scene_id, View.index).where(View.scene_id.in_(scene_ids.values())))
            existing = {(scene_id, index) for scene_id, index in rows.all()}
    session.rollback()  # checking reads every image: not inside a transaction (SQLite's write lock)
    plan = [(folder, index, path) for folder in folders for index, path in enumerate(_colour_files(folder))]
    todo = [item for item in plan if (scene_ids.get(item[0].name), item[1]) not in existing]
    intrinsics = {folder: _intrinsics(folder, root) for folder in folders}
    checked: list[_Checked] = []
    for done, (folder, index, path) in enumerate(todo):
        if progress:
            progress(done, 2 * len(todo), f"checking {path.name}")
        checked.append(_check_one(root, folder, index, path, intrinsics[folder]))
    dataset_id = dataset.id if dataset is not None else None
    written = 0
    for batch in runs(checked, lambda item: item.folder, WRITE_BATCH):
        dataset_id = _write_batch(session, blobs, batch, dataset_id, dataset_name, kind, environment, scene_ids)
        written += len(batch)
        if progress:
            progress(len(todo) + written, 2 * len(todo), batch[-1].path.name)
    if dataset_id is None:  # nothing to write: the dataset is still made, as an empty import asks
        dataset_id = _write_batch(session, blobs, [], None, dataset_name, kind, environment, scene_ids)
    if progress:
        progress(2 * len(todo), 2 * len(todo), "done")
    return ImportReport(dataset_id, len(folders), len(todo), len(plan) - len(todo))


@dataclass(frozen=True)
class _Checked:
    """A colour image (and depth image) found decodable and consistent, with its view's intrinsics."""

    folder: Path
    index: int
    path: Path
    depth_path: Path | None
    intrinsics: Intrinsics


def _check_one(root: Path, folder: Path, index: int, path: Path, given: dict[str, float] | None) -> _Checked:
    depth_path = path.with_name(path.stem + DEPTH_SUFFIX)
    for file in (path, depth_path):
        if file.exists() and not file.resolve().is_relative_to(root.resolve()):
            raise ImportFailed(file, f"is a link to {file.resolve()}, outside the imported folder {root}")
    try:
        decoded = decode_colour(path.read_bytes())
    except ImageError as exc:
        raise ImportFailed(path, exc.message) from None
    if depth_path.is_file():
        try:
            decode_depth(depth_path.read_bytes(), decoded.width, decoded.height)
        except ImageError as exc:
            raise ImportFailed(depth_path, exc.message) from None
    intrinsics = Intrinsics(**given) if given else default_intrinsics(decoded.width, decoded.height)
    return _Checked(folder, index, path, depth_path if depth_path.is_file() else None, intrinsics)


def _write_batch(
    session: Session,
    blobs: BlobStore,
    batch: list[_Checked],
    dataset_id: int | None,
    dataset_name: str,
    kind: DatasetKind,
    environment: Environment,
    scene_ids: dict[str, int],
) -> int:
    """Write one batch (views of one scene) in one transaction; the dataset's id (created with the first batch)."""
    try:
        if dataset_id is None:
            dataset_id = create_dataset(session, DatasetCreate(name=dataset_name, kind=kind), commit=False).id
        for item in batch:
            name = item.folder.name
            if name not in scene_ids:
                created = SceneCreate(dataset_id=dataset_id, name=name, environment=environment)
                scene_ids[name] = create_scene(session, created, commit=False).id
            _import_one(session, blobs, item, scene_ids[name])
        session.commit()
    except BaseException:
        session.rollback()  # the import stops; earlier batches stay and a re-run continues after them
        raise
    return dataset_id


def _import_one(session: Session, blobs: BlobStore, item: _Checked, scene_id: int) -> None:
    colour = item.path.read_bytes()
    depth = item.depth_path.read_bytes() if item.depth_path else None
    try:
        create_view(
            session,
            blobs,
            ViewMeta(scene_id=scene_id, index=item.index, intrinsics=item.intrinsics),
            colour,
            depth,
            commit=False,
        )
    except InvalidInput as exc:
        bad = item.depth_path if exc.field.startswith("depth") and item.depth_path else item.path
        raise ImportFailed(bad, f"{exc.field}: {exc.field_message}") from None
