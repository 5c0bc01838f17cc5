"""``POST /views`` with its labels and a missing view's reason, in one transaction: what a capture upload sends,
so that a retried upload finds the view with its labels (409) and never half of it."""

from __future__ import annotations

import json

from tests.conftest import Api, Catalog, depth_bytes, intrinsics_json, png_bytes


def _files() -> dict[str, tuple[str, bytes, str]]:
    return {"colour": ("c.png", png_bytes(seed=3), "image/png"), "depth": ("d.png", depth_bytes(), "image/png")}


def _label(catalog: Catalog, polygon: list[list[list[float]]] | None = None) -> dict[str, object]:
    return {
        "kind": "object",
        "product_id": catalog.product_id,
        "instance": 1,
        "polygon": polygon or [[[4.0, 4.0], [40.0, 5.0], [38.0, 30.0], [6.0, 28.0]]],
        "source": "synthetic",
        "status": "draft",
        "visible_fraction": 0.9,
    }


def _view_count(admin: Api, catalog: Catalog) -> int:
    return int(admin.get("/api/v1/views", params={"scene_id": catalog.scene_id}).json()["count"])


def test_a_view_and_its_labels_are_stored_together(admin: Api, catalog: Catalog) -> None:
    labels = [_label(catalog), _label(catalog, [[[10.0, 10.0], [20.0, 10.0], [20.0, 20.0]]])]
    done = admin.post(
        "/api/v1/views",
        data={"scene_id": catalog.scene_id, "index": 1, "intrinsics": intrinsics_json(), "labels": json.dumps(labels)},
        files=_files(),
    )
    assert done.status_code == 201, done.text
    view = done.json()
    assert view["label_counts"] == {"object": 2} and view["drafts"] == 2
    stored = admin.get(f"/api/v1/views/{view['id']}/labels").json()["data"]
    assert {label["source"] for label in stored} == {"synthetic"}
    again = admin.post(
        "/api/v1/views",
        data={"scene_id": catalog.scene_id, "index": 1, "intrinsics": intrinsics_json(), "labels": json.dumps(labels)},
        files=_files(),
    )
    assert again.status_code == 409 and "index 1" in again.text
    assert _view_count(admin, catalog) == 2  # the catalog fixture's view 0 and this one, not a second copy
    assert len(admin.get(f"/api/v1/views/{view['id']}/labels").json()["data"]) == 2


def test_one_bad_label_refuses_the_whole_upload(admin: Api, catalog: Catalog) -> None:
    labels = [_label(catalog), _label(catalog, [[[1.0, 1.0], [2.0, 2.0]]])]
    done = admin.post(
        "/api/v1/views",
        data={"scene_id": catalog.scene_id, "index": 2, "intrinsics": intrinsics_json(), "labels": json.dumps(labels)},
        files=_files(),
    )
    assert done.status_code == 422, done.text
    assert done.json()["errors"][0]["field"].startswith("labels[1].polygon")
    assert _view_count(admin, catalog) == 1  # nothing of it stored
    unknown = {**_label(catalog), "product_id": 9999}
    done = admin.post(
        "/api/v1/views",
        data={
            "scene_id": catalog.scene_id,
            "index": 2,
            "intrinsics": intrinsics_json(),
            "labels": json.dumps([unknown]),
        },
        files=_files(),
    )
    assert done.status_code == 422 and done.json()["errors"][0]["field"] == "labels[0].product_id"
    for bad, field in (("{", "labels"), ('{"kind": "object"}', "labels"), ('[{"kind": "nope"}]', "labels[0].kind")):
        done = admin.post(
            "/api/v1/views",
            data={"scene_id": catalog.scene_id, "index": 2, "intrinsics": intrinsics_json(), "labels": bad},
            files=_files(),
        )
        assert done.status_code == 422 and done.json()["errors"][0]["field"] == field, done.text
    assert _view_count(admin, catalog) == 1


def test_a_missing_view_is_stored_with_its_reason_and_no_labels(admin: Api, catalog: Catalog) -> None:
    form = {
        "scene_id": catalog.scene_id,
        "index": 3,
        "intrinsics": intrinsics_json(),
        "status": "missing",
        "missing_reason": "frame dropped: timeout (gave up after 3 attempts)",
    }
    with_labels = admin.post("/api/v1/views", data={**form, "labels": json.dumps([_label(catalog)])})
    assert with_labels.status_code == 422 and with_labels.json()["errors"][0]["field"] == "labels"
    done = admin.post("/api/v1/views", data=form)
    assert done.status_code == 201, done.text
    assert done.json()["status"] == "missing"
    assert done.json()["missing_reason"] == "frame dropped: timeout (gave up after 3 attempts)"
    taken = admin.post(
        "/api/v1/views",
        data={"scene_id": catalog.scene_id, "index": 4, "intrinsics": intrinsics_json(), "missing_reason": "x"},
        files=_files(),
    )
    assert taken.status_code == 422 and taken.json()["errors"][0]["field"] == "missing_reason"
