"""Pre-labeller API: train and run as jobs with progress and cancel, the model registry, click-to-segment."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from sqlalchemy import select

from labeling.masks import iou, polygon_mask
from labeling.prelabel.checkpoints import to_bytes
from labeling.prelabel.nets import NetConfig, build
from labeling.vocabulary import LabelKind, LabelSource
from server.db.engine import Database
from server.db.models import Label, View
from tests.conftest import Api


def _wait(api: Api, job_id: int, timeout_s: float = 120) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    job: dict[str, Any] = {}
    while time.monotonic() < deadline:
        job = api.get(f"/api/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed", "cancelled"):
            return job
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish in {timeout_s} s: {job}")


def test_reviewer_trains_then_prelabels_through_jobs(
    reviewer: Api, annotator: Api, database: Database, single_dataset: int
) -> None:
    body = {"dataset_id": single_dataset, "kind": "object", "steps": 20}  # enough to find both views' objects
    assert annotator.post("/api/v1/prelabel/train", json=body).status_code == 403
    started = reviewer.post("/api/v1/prelabel/train", json=body)
    assert started.status_code == 202, started.text
    job = _wait(reviewer, started.json()["id"])
    assert job["status"] == "succeeded", job["message"]
    assert job["progress"] == 1.0 and job["kind"] == "prelabel-train"
    model_id = job["result"]["model_id"]
    listed = reviewer.get("/api/v1/models", params={"kind": "object"}).json()
    assert listed["count"] == 1 and listed["data"][0]["id"] == model_id
    model = reviewer.get(f"/api/v1/models/{model_id}").json()
    assert model["trained_on"] and model["metrics"]["heldout_iou"] is not None
    with database.write_session() as session:  # leave two views unlabelled for the run
        views = session.scalars(select(View.id).order_by(View.id).limit(2)).all()
        for label in session.scalars(select(Label).where(Label.view_id.in_(views), Label.kind == LabelKind.object)):
            session.delete(label)
        session.commit()
    run = reviewer.post("/api/v1/prelabel/run", json={"dataset_id": single_dataset, "model_id": model_id})
    assert run.status_code == 202
    done = _wait(reviewer, run.json()["id"])
    assert done["status"] == "succeeded" and done["result"]["views"] == 2, done
    assert "views 2/2" in done["message"] or done["message"] == "done"
    with database.read_session() as session:
        drafts = session.scalars(select(Label).where(Label.source == LabelSource.prelabel)).all()
    assert {d.view_id for d in drafts} == set(views) and len(drafts) == done["result"]["labels"]


def test_training_job_can_be_cancelled(reviewer: Api, single_dataset: int) -> None:
    started = reviewer.post("/api/v1/prelabel/train", json={"dataset_id": single_dataset, "epochs": 400}).json()
    deadline = time.monotonic() + 180  # training has begun (past loading the views) on a loaded machine too
    while (seen := reviewer.get(f"/api/v1/jobs/{started['id']}").json())["progress"] < 0.03:
        assert time.monotonic() < deadline, seen
        time.sleep(0.1)
    assert reviewer.post(f"/api/v1/jobs/{started['id']}/cancel").status_code == 200
    job = _wait(reviewer, started["id"])
    assert job["status"] == "cancelled" and job["result"] is None
    assert reviewer.get("/api/v1/models").json()["count"] == 0


def test_bad_requests_name_the_field(reviewer: Api, single_dataset: int) -> None:
    bad = reviewer.post("/api/v1/prelabel/train", json={"dataset_id": single_dataset, "holdout": 2})
    assert bad.status_code == 422 and bad.json()["errors"][0]["field"].endswith("holdout")
    no_steps = reviewer.post("/api/v1/prelabel/train", json={"dataset_id": single_dataset, "steps": 0})
    assert no_steps.status_code == 422 and no_steps.json()["errors"][0]["field"].endswith("steps")
    assert reviewer.post("/api/v1/prelabel/train", json={"dataset_id": 999}).status_code == 404
    assert reviewer.post("/api/v1/prelabel/run", json={"dataset_id": single_dataset, "model_id": 5}).status_code == 404
    corrupt = reviewer.post(
        "/api/v1/models", files={"checkpoint": ("m.pt", b"not a checkpoint")}, data={"name": "mine"}
    )
    assert corrupt.status_code == 422
    assert corrupt.json()["errors"][0]["field"] == "checkpoint"
    assert "not a readable torch checkpoint" in corrupt.json()["errors"][0]["message"]
    assert reviewer.get("/api/v1/models").json()["count"] == 0


def test_a_users_own_checkpoint_is_imported_and_downloads_identically(reviewer: Api) -> None:
    own = to_bytes(build(NetConfig("object", 3, 1, base=4, levels=2)))  # any architecture the config describes
    made = reviewer.post("/api/v1/models", files={"checkpoint": ("m.pt", own)}, data={"name": "mine"})
    assert made.status_code == 201, made.text
    assert made.json()["kind"] == "object" and made.json()["metrics"] == {"imported": True}
    assert made.json()["config"]["base"] == 4
    assert reviewer.get(f"/api/v1/models/{made.json()['id']}/checkpoint").content == own


def test_click_to_segment_outlines_the_clicked_object(annotator: Api, database: Database, single_dataset: int) -> None:
    with database.read_session() as session:
        labels = session.scalars(select(Label).where(Label.kind == LabelKind.object).order_by(Label.area_px.desc()))
        label = next(iter(labels))
        view = session.get(View, label.view_id)
        assert view is not None
        truth = polygon_mask(label.polygon, view.width, view.height)
    import cv2

    dist = cv2.distanceTransform(truth.astype(np.uint8), cv2.DIST_L2, 5)
    y, x = np.unravel_index(int(np.argmax(dist)), dist.shape)
    answer = annotator.post(f"/api/v1/views/{view.id}/click-segment", json={"x": float(x), "y": float(y)})
    assert answer.status_code == 200, answer.text
    proposal = answer.json()
    assert proposal["method"] == "rgbd"
    assert iou(polygon_mask(proposal["polygon"], view.width, view.height), truth) >= 0.85
    outside = annotator.post(f"/api/v1/views/{view.id}/click-segment", json={"x": 700, "y": 10})
    assert outside.status_code == 422 and outside.json()["errors"][0]["field"] == "x"
