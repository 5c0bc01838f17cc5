"""A throw-away SQLite catalog with an admin and the 20 demo products, for the benchmarks that render scenes."""

from __future__ import annotations

from pathlib import Path

from server.blobs import BlobStore
from server.db import migrate
from server.db.engine import Database
from server.db.enums import Role
from server.schemas.users import UserCreate
from server.services.product_assets import install_demo_catalog
from server.services.users import create_user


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
