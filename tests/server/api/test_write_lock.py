"""SQLite's write lock under more writers than the server has threads: every write lands, none waits for ever.

A write request's token lookup begins its write transaction (BEGIN IMMEDIATE, this process's write lock). The
server once kept that transaction open while the request waited for a worker thread to run its route, and every
thread was taken by writers waiting for the lock: the server stood still (the load bench's SQLite standstill with
50 annotators). Here the server gets three threads and twenty-four writers.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.routing import APIRoute
from sqlalchemy import text

from server.api.app import create_app
from server.api.deps import SessionRoute
from server.db import engine as db_engine
from server.db.engine import Database
from server.settings import Settings
from tests.conftest import Api, Catalog, LiveServer, Tokens

pytestmark = [pytest.mark.live, pytest.mark.sqlite_only]

THREADS = 3
WRITERS = 24
WRITES = 4


@pytest.fixture
def settings(tmp_path: Path, db_url: str) -> Settings:
    return Settings(data_dir=tmp_path / "data", database_url=db_url, jobs_in_process=False, api_threads=THREADS)


def _label(annotator: Api, catalog: Catalog) -> int:
    answer = annotator.post(
        "/api/v1/labels", json={"view_id": catalog.view_id, "kind": "object", "polygon": [[[1, 1], [30, 1], [30, 20]]]}
    )
    assert answer.status_code == 201, answer.text
    return int(answer.json()["id"])


def test_more_writers_than_threads_all_land(
    live_server: LiveServer, annotator: Api, catalog: Catalog, tokens: Tokens
) -> None:
    label_ids = [_label(annotator, catalog) for _ in range(WRITERS)]

    def writer(label_id: int) -> list[int]:
        url = f"{live_server.url}/api/v1/labels/{label_id}"
        statuses = []
        with httpx.Client(headers=Tokens.header(tokens.annotator), timeout=20) as http:
            for i in range(WRITES):
                revision = http.get(url).json()["revision"]
                statuses.append(http.patch(url, json={"revision": revision, "instance": i + 1}).status_code)
        return statuses

    with ThreadPoolExecutor(WRITERS) as pool:
        statuses = [s for result in pool.map(writer, label_ids) for s in result]
    assert statuses == [200] * (WRITERS * WRITES)
    for label_id in label_ids:
        label = annotator.get(f"/api/v1/labels/{label_id}").json()
        assert (label["instance"], label["revision"]) == (WRITES, 1 + WRITES)


def test_a_writer_that_waits_past_the_busy_timeout_is_told_503_and_changes_nothing(
    live_server: LiveServer,
    annotator: Api,
    catalog: Catalog,
    database: Database,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    label_id = _label(annotator, catalog)
    seen = annotator.get(f"/api/v1/labels/{label_id}").json()
    monkeypatch.setattr(db_engine, "SQLITE_BUSY_TIMEOUT_MS", 300)
    with database.write_session() as holder:  # another writer of this process keeps the write lock
        holder.execute(text("SELECT 1"))
        answer = annotator.patch(f"/api/v1/labels/{label_id}", json={"revision": seen["revision"], "instance": 7})
        holder.rollback()
    assert answer.status_code == 503, answer.text
    assert answer.headers["retry-after"] == "1"
    assert "database is busy" in answer.json()["detail"]
    assert annotator.get(f"/api/v1/labels/{label_id}").json()["revision"] == seen["revision"]
    again = annotator.patch(f"/api/v1/labels/{label_id}", json={"revision": seen["revision"], "instance": 7})
    assert again.status_code == 200, again.text


def _api_routes(routes: list[Any]) -> list[APIRoute]:
    out: list[APIRoute] = []
    for route in routes:
        if isinstance(route, APIRoute):
            out.append(route)
        elif hasattr(route, "original_router"):  # an included router (FastAPI keeps them as branches)
            out.extend(_api_routes(route.original_router.routes))
    return out


def test_every_sync_route_ends_its_read_only_transaction(database: Database, settings: Settings) -> None:
    routes = _api_routes(create_app(settings, database).routes)
    assert len(routes) > 50
    assert [r.path for r in routes if not isinstance(r, SessionRoute)] == []
