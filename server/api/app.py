"""The FastAPI application: mounts the routers, the web pages and the error handlers; nothing else."""

from __future__ import annotations

import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

import anyio.to_thread
import swagger_ui_bundle
from fastapi import APIRouter, FastAPI
from fastapi.staticfiles import StaticFiles

import web
from server.api import browse, errors, pages
from server.api.csrf import OriginCheck
from server.api.deps import SESSION_COOKIE
from server.api.headers import SecurityHeaders
from server.api.limits import BodySizeLimit, PointBudget
from server.api.routes import datasets, exports, jobs, labels, prelabel, products, scenes, trials, users, views
from server.blobs import BlobStore
from server.db.engine import Database
from server.job_worker import JobWorker
from server.settings import Settings, get_settings

log = logging.getLogger(__name__)
API_PREFIX = "/api/v1"


def create_app(settings: Settings | None = None, db: Database | None = None) -> FastAPI:
    """Build the app for ``settings``; the database must already be migrated (``textpnp db upgrade``)."""
    settings = settings or get_settings()
    database = db or Database(settings.resolved_database_url)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # sync routes run in anyio's worker threads: how many requests one process works on at once
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.api_threads
        # Jobs run in job workers; this process runs them too on SQLite (the one-command demo) and in any case
        # reaps the jobs of workers that died, so no job stays "running" for ever.
        threads = settings.job_concurrency if settings.runs_jobs_in_process else 0
        worker = JobWorker(database, app.state.blobs, settings, threads, role="api")
        worker.reap()
        app.state.jobs = worker.start()
        # Everything loaded so far (numpy, torch, shapely, SQLAlchemy's mappers: ~300,000 objects) lives as long
        # as the process; out of the collector's sight, a request that allocates many containers (a 100,000-point
        # polygon is 100,000 lists) no longer pays full collections over all of it: parsing that body took
        # 150 ms, 30 ms frozen.
        gc.collect()
        gc.freeze()
        yield
        worker.stop(drain=5.0)
        if db is None:
            database.dispose()

    app = FastAPI(
        title="textpnp",
        version="0.1.0",
        summary="Datasets and labels for pick-and-place with semantic labels (brand names, barcodes).",
        lifespan=lifespan,
        docs_url=None,  # served below from local files: works offline and under the Content-Security-Policy
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.db = database
    app.state.blobs = BlobStore(settings.resolved_blob_dir)

    api = APIRouter(prefix=API_PREFIX, responses=errors.DOCUMENTED)
    for module in (users, products, datasets, scenes, views, labels, jobs, exports, prelabel, trials):
        api.include_router(module.router)
    app.include_router(api)
    app.include_router(pages.router)
    app.include_router(browse.router)
    app.mount("/static/swagger-ui", StaticFiles(directory=swagger_ui_bundle.swagger_ui_path), name="swagger-ui")
    app.mount("/static", StaticFiles(directory=Path(web.__file__).parent / "static"), name="static")
    errors.install(app)
    max_vertices, max_parts = settings.max_polygon_vertices, settings.max_label_parts
    app.add_middleware(
        PointBudget,
        max_vertices=max_vertices,
        max_parts=max_parts,
        prefix=API_PREFIX,
        max_request_vertices=settings.max_request_vertices,
    )
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_upload_bytes)  # outside PointBudget: caps what it holds
    app.add_middleware(OriginCheck, session_cookie=SESSION_COOKIE)
    app.add_middleware(SecurityHeaders)
    return app
