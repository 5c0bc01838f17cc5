"""Shared fixtures: a fresh, migrated database per test (SQLite always, PostgreSQL when configured).

Set ``TEXTPNP_TEST_POSTGRES_URL`` (e.g. ``postgresql+psycopg://postgres@127.0.0.1:5433/postgres``) to run every
database test on PostgreSQL too; ``.ci/run`` starts such a server.
"""

from __future__ import annotations

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    # The suite runs in as many processes as the machine has cores (pytest -n): one thread each for torch's and
    # OpenMP's pools, or their spinning threads crowd each other out (a 25 s training took 500 s oversubscribed).
    # Set before anything imports torch; the textpnp processes the tests start inherit it.
    os.environ.setdefault("OMP_NUM_THREADS", "1")

import io
import shutil
import subprocess
import sys
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image
from sqlalchemy import Engine, create_engine, text
from sqlalchemy.engine import make_url

from server.api.app import create_app
from server.blobs import BlobStore
from server.db import migrate
from server.db.engine import Database
from server.db.enums import Role
from server.schemas.users import UserCreate
from server.services.users import create_user
from server.settings import Settings
from tests.synthetic import Rendered, render, write_dataset

PG_URL = os.environ.get("TEXTPNP_TEST_POSTGRES_URL")
BACKENDS = ["sqlite", "postgresql"] if PG_URL else ["sqlite"]


@dataclass
class Tokens:
    admin: str
    reviewer: str
    annotator: str
    annotator2: str

    @staticmethod
    def header(token: str) -> dict[str, str]:
        return {"Authorization": f"Bearer {token}"}


@dataclass
class FreshDb:
    url: str
    tokens: Tokens


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "fresh_db" in metafunc.fixturenames:
        # sqlite_only: the database is only where the command stores its result; one backend is enough
        backends = ["sqlite"] if metafunc.definition.get_closest_marker("sqlite_only") else BACKENDS
        metafunc.parametrize("fresh_db", backends, indirect=True)


def _seed_users(url: str) -> Tokens:
    """Migrate ``url`` and create the four test users (scrypt hashing is slow on purpose: do it once)."""
    migrate.upgrade(url)
    db = Database(url)
    made = {}
    with db.write_session() as session:
        for name, role in (
            ("admin", Role.admin),
            ("rita", Role.reviewer),
            ("anna", Role.annotator),
            ("otto", Role.annotator),
        ):
            made[name] = create_user(session, UserCreate(name=name, role=role, password=f"{name}-password")).token
    db.dispose()
    return Tokens(made["admin"], made["rita"], made["anna"], made["otto"])


@pytest.fixture(scope="session")
def sqlite_template(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Tokens]:
    path = tmp_path_factory.mktemp("template") / "template.db"
    return path, _seed_users(f"sqlite:///{path}")


def _pg_admin_engine() -> Engine:
    assert PG_URL is not None
    return create_engine(PG_URL, isolation_level="AUTOCOMMIT")


def _pg_url(name: str) -> str:
    assert PG_URL is not None
    return make_url(PG_URL).set(database=name).render_as_string(hide_password=False)


@pytest.fixture(scope="session")
def pg_template() -> Iterator[tuple[str, Tokens]]:
    """A migrated, seeded template; each test clones it (CREATE DATABASE … TEMPLATE), which takes ~50 ms."""
    if PG_URL is None:
        pytest.skip("TEXTPNP_TEST_POSTGRES_URL not set")
    name = f"textpnp_tpl_{uuid.uuid4().hex[:8]}"
    engine = _pg_admin_engine()
    with engine.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}"'))
    tokens = _seed_users(_pg_url(name))
    yield name, tokens
    with engine.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    engine.dispose()


@pytest.fixture
def fresh_db(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[FreshDb]:
    """A fresh database at the newest migration with the four test users, for this test alone."""
    if request.param == "sqlite":
        template, tokens = request.getfixturevalue("sqlite_template")
        path = tmp_path / "textpnp.db"
        shutil.copyfile(template, path)
        yield FreshDb(f"sqlite:///{path}", tokens)
        return
    template_name, tokens = request.getfixturevalue("pg_template")
    name = f"textpnp_t_{uuid.uuid4().hex[:10]}"
    engine = _pg_admin_engine()
    with engine.connect() as conn:
        conn.execute(text(f'CREATE DATABASE "{name}" TEMPLATE "{template_name}"'))
    yield FreshDb(_pg_url(name), tokens)
    with engine.connect() as conn:
        conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    engine.dispose()


@pytest.fixture
def db_url(fresh_db: FreshDb) -> str:
    return fresh_db.url


@pytest.fixture
def tokens(fresh_db: FreshDb) -> Tokens:
    return fresh_db.tokens


@pytest.fixture
def settings(tmp_path: Path, db_url: str) -> Settings:
    # jobs run in the app's own worker on both databases, picked up at once (the cross-process workers have their
    # own tests: tests/server/test_job_worker*.py)
    return Settings(
        data_dir=tmp_path / "data", database_url=db_url, max_upload_mb=4, jobs_in_process=True, job_poll_s=0.1
    )


@pytest.fixture
def database(settings: Settings) -> Iterator[Database]:
    db = Database(settings.resolved_database_url)
    yield db
    db.dispose()


@pytest.fixture
def blobs(settings: Settings) -> BlobStore:
    return BlobStore(settings.resolved_blob_dir)


@pytest.fixture
def client(settings: Settings, database: Database) -> Iterator[TestClient]:
    with TestClient(create_app(settings, database)) as test_client:
        yield test_client


class Api:
    """A TestClient bound to one user's token."""

    def __init__(self, client: TestClient, token: str | None) -> None:
        self.client = client
        self.headers = Tokens.header(token) if token else {}

    def get(self, url: str, headers: dict[str, str] | None = None, **kw: object):  # type: ignore[no-untyped-def]
        return self.client.get(url, headers=headers or self.headers, **kw)  # type: ignore[arg-type]

    def post(self, url: str, **kw: object):  # type: ignore[no-untyped-def]
        return self.client.post(url, headers=self.headers, **kw)  # type: ignore[arg-type]

    def patch(self, url: str, **kw: object):  # type: ignore[no-untyped-def]
        return self.client.patch(url, headers=self.headers, **kw)  # type: ignore[arg-type]

    def put(self, url: str, **kw: object):  # type: ignore[no-untyped-def]
        return self.client.put(url, headers=self.headers, **kw)  # type: ignore[arg-type]

    def delete(self, url: str, **kw: object):  # type: ignore[no-untyped-def]
        return self.client.delete(url, headers=self.headers, **kw)  # type: ignore[arg-type]


@pytest.fixture
def admin(client: TestClient, tokens: Tokens) -> Api:
    return Api(client, tokens.admin)


@pytest.fixture
def reviewer(client: TestClient, tokens: Tokens) -> Api:
    return Api(client, tokens.reviewer)


@pytest.fixture
def annotator(client: TestClient, tokens: Tokens) -> Api:
    return Api(client, tokens.annotator)


@pytest.fixture
def annotator2(client: TestClient, tokens: Tokens) -> Api:
    return Api(client, tokens.annotator2)


@pytest.fixture
def anonymous(client: TestClient) -> Api:
    return Api(client, None)


def png_bytes(width: int = 64, height: int = 48, seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    out = io.BytesIO()
    Image.fromarray(rng.integers(0, 255, (height, width, 3), dtype=np.uint8)).save(out, format="PNG")
    return out.getvalue()


def depth_bytes(width: int = 64, height: int = 48, mm: int = 700, dtype: type = np.uint16) -> bytes:
    out = io.BytesIO()
    Image.fromarray(np.full((height, width), mm, dtype=dtype)).save(out, format="PNG")
    return out.getvalue()


def intrinsics_json(width: int = 64, height: int = 48) -> str:
    return f'{{"fx": 60, "fy": 60, "cx": {width / 2}, "cy": {height / 2}, "width": {width}, "height": {height}}}'


@dataclass
class Catalog:
    product_id: int
    dataset_id: int
    scene_id: int
    view_id: int


@pytest.fixture
def catalog(admin: Api) -> Catalog:
    """One product, dataset, scene and 64 × 48 view, made through the API."""
    return make_catalog(admin)


def make_catalog(admin: Api) -> Catalog:
    """Make one product, dataset, scene and 64 × 48 view through ``admin``'s API client."""
    product = admin.post(
        "/api/v1/products",
        json={
            "slug": "aurora",
            "shape": "box",
            "brand_text": "AURORA",
            "size_mm": {"width": 140, "depth": 80, "height": 60},
        },
    )
    assert product.status_code == 201, product.text
    dataset = admin.post("/api/v1/datasets", json={"name": "train", "kind": "real_train"})
    assert dataset.status_code == 201, dataset.text
    scene = admin.post(
        "/api/v1/scenes",
        json={
            "dataset_id": dataset.json()["id"],
            "name": "s1",
            "environment": "real",
            "subset": "single-1",
            "objects": [{"product_id": product.json()["id"], "instance": 1, "brand_facing": "up"}],
        },
    )
    assert scene.status_code == 201, scene.text
    view = admin.post(
        "/api/v1/views",
        data={"scene_id": scene.json()["id"], "index": 0, "intrinsics": intrinsics_json()},
        files={"colour": ("c.png", png_bytes(), "image/png"), "depth": ("d.png", depth_bytes(), "image/png")},
    )
    assert view.status_code == 201, view.text
    return Catalog(product.json()["id"], dataset.json()["id"], scene.json()["id"], view.json()["id"])


@dataclass
class LiveServer:
    url: str


@pytest.fixture
def live_server(settings: Settings, database: Database) -> Iterator[LiveServer]:
    """The app served by a real uvicorn on a free loopback port, in a background thread."""
    import socket
    import threading
    import time

    import uvicorn

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = uvicorn.Server(
        uvicorn.Config(create_app(settings, database), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.02)
    yield LiveServer(f"http://127.0.0.1:{port}")
    server.should_exit = True
    thread.join(timeout=10)


TEXTPNP = Path(sys.executable).with_name("textpnp")

Run = Callable[..., subprocess.CompletedProcess[str]]


@pytest.fixture
def textpnp(tmp_path: Path, db_url: str) -> Run:
    """Run the installed ``textpnp`` command against this test's database and a data folder of its own."""
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": db_url}

    def run(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        done = subprocess.run([str(TEXTPNP), *args], env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path)
        if check and done.returncode != 0:
            raise AssertionError(f"textpnp {' '.join(args)} failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
        return done

    return run


@pytest.fixture
def screenshots(tmp_path: Path) -> Path:
    """Where a test's screenshots go: its own temporary folder, so a test run leaves the checkout as it was;
    ``TEXTPNP_SCREENSHOTS=docs/screenshots`` renews the README's pictures instead."""
    folder = Path(os.environ.get("TEXTPNP_SCREENSHOTS") or tmp_path / "screenshots")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture(scope="session")
def single_scenes(tmp_path_factory: pytest.TempPathFactory) -> Rendered:
    """6 scenes × 6 views of one demo product each, rendered once per session."""
    return render(tmp_path_factory.mktemp("single-scenes"), scenes=6, views=6, objects=1, seed=11)


@pytest.fixture
def single_dataset(database: Database, blobs: BlobStore, single_scenes: Rendered) -> int:
    """The session's single-object scenes written into this test's database as dataset ``single``."""
    return write_dataset(database, blobs, single_scenes, "single")


@pytest.fixture(scope="session")
def object_checkpoint(tmp_path_factory: pytest.TempPathFactory, single_scenes: Rendered) -> bytes:
    """An object pre-labeller trained once per session (through the training service) on the single scenes."""
    from server.db.enums import ModelKind
    from server.db.models import PrelabelModel
    from server.services.prelabel_train import TrainRequest, train_model

    root = tmp_path_factory.mktemp("object-model")
    url = f"sqlite:///{root / 'train.db'}"
    migrate.upgrade(url)
    db = Database(url)
    blobs = BlobStore(root / "blobs")
    with db.write_session() as session:
        create_user(session, UserCreate(name="admin", role=Role.admin, password="admin-password"))
    dataset_id = write_dataset(db, blobs, single_scenes, "single")
    result = train_model(db, blobs, TrainRequest(dataset_id, ModelKind.object, steps=120), None, lambda f, m: True)
    with db.read_session() as session:
        model = session.get(PrelabelModel, result["model_id"])
        assert model is not None
        blob = blobs.get(model.checkpoint_blob)
    db.dispose()
    return blob
