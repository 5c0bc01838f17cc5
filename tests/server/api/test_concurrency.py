"""Concurrent writers over real HTTP to uvicorn: every write lands or is told it conflicted, none is lost."""

from __future__ import annotations

import logging
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from tests.conftest import Api, Catalog, LiveServer, Tokens

pytestmark = pytest.mark.live

WORKERS = 8
INCREMENTS = 6


def test_concurrent_read_modify_write_loses_no_increment(
    live_server: LiveServer, annotator: Api, catalog: Catalog, tokens: Tokens
) -> None:
    label = annotator.post(
        "/api/v1/labels", json={"view_id": catalog.view_id, "kind": "object", "polygon": [[[1, 1], [30, 1], [30, 20]]]}
    ).json()
    url = f"{live_server.url}/api/v1/labels/{label['id']}"

    def worker(_: int) -> int:
        conflicts = 0
        with httpx.Client(headers=Tokens.header(tokens.annotator), timeout=30) as http:
            for _ in range(INCREMENTS):
                while True:
                    seen = http.get(url).json()
                    answer = http.patch(url, json={"revision": seen["revision"], "instance": seen["instance"] + 1})
                    if answer.status_code == 200:
                        break
                    assert answer.status_code == 409, answer.text
                    assert answer.json()["current"]["revision"] > seen["revision"]
                    conflicts += 1
        return conflicts

    with ThreadPoolExecutor(WORKERS) as pool:
        conflicts = sum(pool.map(worker, range(WORKERS)))
    logging.getLogger(__name__).info("%d conflicts were retried", conflicts)
    final = annotator.get(f"/api/v1/labels/{label['id']}").json()
    assert final["instance"] == WORKERS * INCREMENTS
    assert final["revision"] == 1 + WORKERS * INCREMENTS
    history = annotator.get(f"/api/v1/labels/{label['id']}/history").json()
    assert len(history) == 1 + WORKERS * INCREMENTS


def test_concurrent_creates_on_one_view_all_land(
    live_server: LiveServer, annotator: Api, catalog: Catalog, tokens: Tokens
) -> None:
    def worker(i: int) -> int:
        with httpx.Client(headers=Tokens.header(tokens.annotator), timeout=30) as http:
            body = {
                "view_id": catalog.view_id,
                "kind": "object",
                "instance": i,
                "polygon": [[[1, 1], [30, 1], [30, 20]]],
            }
            answer = http.post(f"{live_server.url}/api/v1/labels", json=body)
            assert answer.status_code == 201, answer.text
            return int(answer.json()["view_labels_revision"])

    with ThreadPoolExecutor(WORKERS) as pool:
        revisions = sorted(pool.map(worker, range(20)))
    # every write got its own view revision: none was folded into another
    assert revisions == list(range(2, 22))
    labels = annotator.get(f"/api/v1/views/{catalog.view_id}/labels").json()
    assert labels["count"] == 20 and labels["labels_revision"] == 21
