"""A throw-away SQLite catalog with an admin and the 20 demo products, for the benchmarks that render scenes."""

from __future__ import annotations

import logging
import time
from pathlib import Path

from sqlalchemy.orm import Session

from server.blobs import BlobStore
from server.db import migrate
from server.db.engine import Database
from server.db.enums import Role
from server.db.models import User
from server.schemas.users import UserCreate
from server.services.datasets import dataset_by_name
from server.services.product_assets import install_demo_catalog
from server.services.synthetic import generate
from server.services.users import create_user
from synth.generate import GenerateRequest

log = logging.getLogger(__name__)


def demo_db(folder: Path, name: str) -> tuple[Database, BlobStore, int]:
    """Migrated ``<folder>/<name>.db`` with user ``bench`` (admin) and the demo catalog; returns the user id."""
    url = f"sqlite:///{folder / name}.db"
    migrate.upgrade(url)
    db = Database(url)
    blobs = BlobStore(folder / "blobs")
    with db.write_session() as session:
        user = create_user(session, UserCreate(name="bench", role=Role.admin, password="bench-password")).user
        install_demo_catalog(session, blobs)
        return db, blobs, user.id


def quiet(_fraction: float, _message: str) -> bool:
    """A training report that prints nothing and never cancels."""
    return True


def generate_set(db: Database, blobs: BlobStore, user_id: int, request: GenerateRequest) -> float:
    """Render ``request`` into the catalog through the generator service; returns the wall time (s)."""
    start = time.perf_counter()
    with db.write_session() as session:
        user = session.get(User, user_id)
        assert user is not None
        report = generate(session, blobs, request, user, lambda done, total, views: None, None)
    log.info("%s: %d views written", request.dataset, report.views_written)
    return time.perf_counter() - start


def dataset_id(session: Session, name: str) -> int:
    """The id of dataset ``name``; exits naming it when there is none."""
    dataset = dataset_by_name(session, name)
    if dataset is None:
        raise SystemExit(f"no dataset {name!r}")
    return dataset.id
