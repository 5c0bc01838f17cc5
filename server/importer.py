"""Import a folder of colour images (with optional ``*_depth.png`` beside them) as views of a dataset.

Layout: either ``DIR/*.png|jpg`` (one scene named after the folder) or ``DIR/<scene>/*.png|jpg`` (one scene per
sub-folder). An optional ``intrinsics.json`` (``{"fx", "fy", "cx", "cy"}`` in px) in a scene folder or in DIR
applies to its images; without one, SR300-like intrinsics scaled to the image width are assumed.
The import is one transaction: a bad file stops it and nothing is stored. Re-running skips views already there.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from labeling.vocabulary import Environment
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.db.models import Scene, View
from server.images import ImageError, decode_colour
from server.schemas.datasets import DatasetCreate
from server.schemas.scenes import SceneCreate
from server.schemas.views import Intrinsics, ViewMeta
from server.services.datasets import create_dataset, dataset_by_name
from server.services.errors import InvalidInput, ServiceError
from server.services.scenes import create_scene
from server.services.views import create_view

COLOUR_SUFFIXES = (".png", ".jpg", ".jpeg")
DEPTH_SUFFIX = "_depth.png"
SR300_FX_AT_640 = 615.0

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
    """Import the images under ``root`` into dataset ``dataset_name`` (created when missing)."""
    folders = _scene_folders(root)
    plan = [(folder, index, path) for folder in folders for index, path in enumerate(_colour_files(folder))]
    created = skipped = 0
    try:
        dataset = dataset_by_name(session, dataset_name) or create_dataset(
            session, DatasetCreate(name=dataset_name, kind=kind), commit=False
        )
        scenes: dict[Path, Scene] = {}
        for done, (folder, index, path) in enumerate(plan):
            if progress:
                progress(done, len(plan), path.name)
            if folder not in scenes:
                existing = session.scalar(
                    select(Scene).where(Scene.dataset_id == dataset.id, Scene.name == folder.name)
                )
                scenes[folder] = existing or create_scene(
                    session,
                    SceneCreate(dataset_id=dataset.id, name=folder.name, environment=environment),
                    commit=False,
                )
            scene = scenes[folder]
            if session.scalar(select(View.id).where(View.scene_id == scene.id, View.index == index)) is not None:
                skipped += 1
                continue
            _import_one(session, blobs, root, folder, path, scene.id, index)
            created += 1
        session.commit()
    except BaseException:
        session.rollback()
        raise
    if progress:
        progress(len(plan), len(plan), "done")
    return ImportReport(dataset.id, len(folders), created, skipped)


def _import_one(
    session: Session, blobs: BlobStore, root: Path, folder: Path, path: Path, scene_id: int, index: int
) -> None:
    colour = path.read_bytes()
    depth_path = path.with_name(path.stem + DEPTH_SUFFIX)
    depth = depth_path.read_bytes() if depth_path.is_file() else None
    try:
        decoded = decode_colour(colour)
    except ImageError as exc:
        raise ImportFailed(path, exc.message) from None
    given = _intrinsics(folder, root)
    intrinsics = Intrinsics(**given) if given else default_intrinsics(decoded.width, decoded.height)
    try:
        create_view(
            session,
            blobs,
            ViewMeta(scene_id=scene_id, index=index, intrinsics=intrinsics),
            colour,
            depth,
            commit=False,
        )
    except InvalidInput as exc:
        bad = depth_path if exc.field.startswith("depth") else path
        raise ImportFailed(bad, f"{exc.field}: {exc.field_message}") from None
