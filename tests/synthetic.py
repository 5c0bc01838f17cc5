"""Synthetic scenes rendered once per test session, written into each test's own database on demand."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import select

from server.blobs import BlobStore
from server.db import migrate
from server.db.engine import Database
from server.db.enums import DatasetKind, Role
from server.db.models import User
from server.schemas.datasets import DatasetCreate
from server.services.datasets import create_dataset
from server.services.product_assets import install_demo_catalog
from server.services.synthetic import load_catalog, write_scene
from synth.generate import GenerateRequest, SceneRecord, render_scene, scene_name


@dataclass(frozen=True)
class Rendered:
    scenes: list[SceneRecord]
    request: GenerateRequest


def render(root: Path, scenes: int, views: int, objects: int, seed: int, brand_down: float = 0.0) -> Rendered:
    """Render ``scenes`` scenes (no augmentation) with a catalog of the demo products in ``root``."""
    url = f"sqlite:///{root / 'render.db'}"
    migrate.upgrade(url)
    db = Database(url)
    blobs = BlobStore(root / "blobs")
    with db.write_session() as session:
        install_demo_catalog(session, blobs)
        catalog = load_catalog(session, blobs)
    db.dispose()
    request = GenerateRequest("rendered", scenes, views, objects, augment=False, seed=seed, brand_down=brand_down)
    return Rendered([render_scene(n, request, catalog) for n in range(scenes)], request)


def write_dataset(database: Database, blobs: BlobStore, rendered: Rendered, name: str) -> int:
    """Install the demo catalog and write the rendered scenes as dataset ``name``; returns its id."""
    with database.write_session() as session:
        install_demo_catalog(session, blobs)
        user = session.scalar(select(User).where(User.role == Role.admin).order_by(User.id))
        assert user is not None
        dataset = create_dataset(session, DatasetCreate(name=name, kind=DatasetKind.virtual_train))
        for scene in rendered.scenes:
            assert scene.name == scene_name(scene.number)
            write_scene(session, blobs, dataset.id, scene, user)
        return dataset.id
