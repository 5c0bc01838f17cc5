"""Export jobs through the API: progress on the job, a zip to download, bad requests refused up front."""

from __future__ import annotations

import io
import json
import time
import zipfile

from tests.conftest import Api, Catalog

RECT = [[[10, 10], [50, 10], [50, 30], [10, 30]]]


def test_export_job_runs_and_downloads_a_zip(admin: Api, reviewer: Api, catalog: Catalog) -> None:
    reviewer.post(
        "/api/v1/labels",
        json={
            "view_id": catalog.view_id,
            "kind": "brandname",
            "product_id": catalog.product_id,
            "polygon": RECT,
            "status": "accepted",
        },
    )
    started = admin.post("/api/v1/exports", json={"format": "coco", "dataset_id": catalog.dataset_id})
    assert started.status_code == 202, started.text
    job_id = started.json()["id"]
    deadline = time.monotonic() + 30
    while (job := admin.get(f"/api/v1/jobs/{job_id}").json())["status"] not in ("succeeded", "failed"):
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert job["status"] == "succeeded", job
    assert job["progress"] == 1.0 and job["result"]["manifest"]["labels"] == 1
    download = admin.get(f"/api/v1/exports/{job_id}/download")
    assert download.status_code == 200 and download.headers["content-type"] == "application/zip"
    archive = zipfile.ZipFile(io.BytesIO(download.content))
    coco = json.loads(archive.read("annotations/all.json"))
    assert coco["annotations"][0]["area"] == 800
    categories = admin.get("/api/v1/exports/categories").json()
    assert categories[0] == {"id": 1, "name": "object", "kind": "object", "product": None}
    assert coco["annotations"][0]["category_id"] == next(c["id"] for c in categories if c["name"] == "brandname/aurora")


def test_bad_export_requests(admin: Api, catalog: Catalog) -> None:
    fmt = admin.post("/api/v1/exports", json={"format": "pascal", "dataset_id": catalog.dataset_id})
    assert fmt.status_code == 422 and fmt.json()["errors"][0]["field"] == "format"
    split = admin.post("/api/v1/exports", json={"format": "coco", "dataset_id": catalog.dataset_id, "split": "train=2"})
    assert split.status_code == 422 and split.json()["errors"][0]["field"] == "split"
    assert admin.post("/api/v1/exports", json={"format": "coco", "dataset_id": 999}).status_code == 404
    assert admin.get("/api/v1/jobs").json()["count"] == 0
