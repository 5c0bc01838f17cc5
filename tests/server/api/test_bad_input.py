"""Every bad input of the catalog issue: a 4xx naming the field and the problem, and nothing stored."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from PIL import Image

from tests.conftest import Api, Catalog, depth_bytes, intrinsics_json, png_bytes

RECT = [[[10, 10], [50, 10], [50, 30], [10, 30]]]


def label_count(api: Api) -> int:
    return int(api.get("/api/v1/labels").json()["count"])


def view_count(api: Api) -> int:
    return int(api.get("/api/v1/views").json()["count"])


@pytest.mark.parametrize(
    ("polygon", "field", "needle"),
    [
        ([[[10, 10], [20, 20]]], "polygon[0]", "at least 3"),
        ([[[10, 10], [20, 10], [float("nan"), 20]]], "polygon[0][2]", "finite"),
        ([[[10, 10], [20, 10], ["x", 20]]], "polygon[0][2]", "number"),
        ([[[10, 10], [20, 10], [None, 20]]], "polygon[0][2]", "number"),
        ([[[10, 10], [20, 10], [70, 20]]], "polygon[0][2]", "outside"),
        ([[[10, 10], [30, 30], [30, 10], [10, 30]]], "polygon[0]", "intersects itself"),
        ([[[10, 10], [20, 20], [30, 30]]], "polygon[0]", "zero area"),
        ([], "polygon", "non-empty"),
        ("square", "polygon", "list"),
    ],
)
def test_bad_polygons(annotator: Api, catalog: Catalog, polygon: object, field: str, needle: str) -> None:
    answer = annotator.client.post(
        "/api/v1/labels",
        content=json.dumps({"view_id": catalog.view_id, "kind": "object", "polygon": polygon}),
        headers={**annotator.headers, "content-type": "application/json"},
    )
    assert answer.status_code == 422, answer.text
    errors = answer.json()["errors"]
    assert errors[0]["field"] == field
    assert needle in errors[0]["message"] or needle in answer.json()["detail"]
    assert label_count(annotator) == 0


def test_bad_polygon_on_update_changes_nothing(annotator: Api, catalog: Catalog) -> None:
    label = annotator.post(
        "/api/v1/labels", json={"view_id": catalog.view_id, "kind": "object", "polygon": RECT}
    ).json()
    answer = annotator.patch(f"/api/v1/labels/{label['id']}", json={"revision": 1, "polygon": [[[1, 1], [2, 2]]]})
    assert answer.status_code == 422
    after = annotator.get(f"/api/v1/labels/{label['id']}").json()
    assert after["polygon"] == label["polygon"] and after["revision"] == 1
    assert len(annotator.get(f"/api/v1/labels/{label['id']}/history").json()) == 1


def test_unknown_kind_product_and_view(annotator: Api, catalog: Catalog) -> None:
    kind = annotator.post("/api/v1/labels", json={"view_id": catalog.view_id, "kind": "logo", "polygon": RECT})
    assert kind.status_code == 422
    assert kind.json()["errors"][0]["field"] == "kind"
    product = annotator.post(
        "/api/v1/labels", json={"view_id": catalog.view_id, "kind": "object", "product_id": 999, "polygon": RECT}
    )
    assert product.status_code == 422
    assert product.json()["errors"][0] == {"field": "product_id", "message": "product 999 does not exist"}
    view = annotator.post("/api/v1/labels", json={"view_id": 999, "kind": "object", "polygon": RECT})
    assert view.status_code == 422 and view.json()["errors"][0]["field"] == "view_id"
    assert label_count(annotator) == 0


def test_malformed_json(annotator: Api) -> None:
    answer = annotator.client.post(
        "/api/v1/labels",
        content=b'{"view_id": 1, "kind": ',
        headers={**annotator.headers, "content-type": "application/json"},
    )
    assert answer.status_code == 400
    assert answer.json()["errors"][0]["field"] == "body"
    assert "malformed JSON" in answer.json()["detail"]


@pytest.mark.parametrize(
    "path",
    [
        "/api/v1/views/999",
        "/api/v1/labels/999",
        "/api/v1/scenes/999",
        "/api/v1/products/999",
        "/api/v1/datasets/999",
        "/api/v1/jobs/999",
    ],
)
def test_ids_that_do_not_exist(admin: Api, path: str) -> None:
    answer = admin.get(path)
    assert answer.status_code == 404
    assert "999 does not exist" in answer.json()["detail"]


def upload(api: Api, catalog: Catalog, colour: bytes | None, depth: bytes | None = None, **data: object):  # type: ignore[no-untyped-def]
    files = {}
    if colour is not None:
        files["colour"] = ("c.png", colour, "application/octet-stream")
    if depth is not None:
        files["depth"] = ("d.png", depth, "application/octet-stream")
    form = {"scene_id": catalog.scene_id, "index": 5, "intrinsics": intrinsics_json(), **data}
    return api.post("/api/v1/views", data=form, files=files)


def eight_bit_png(width: int = 64, height: int = 48) -> bytes:
    out = io.BytesIO()
    Image.fromarray(np.zeros((height, width), dtype=np.uint8)).save(out, format="PNG")
    return out.getvalue()


@pytest.mark.parametrize(
    ("kwargs", "field", "needle"),
    [
        ({"colour": b"not an image at all"}, "colour", "not a decodable image"),
        ({"colour": png_bytes()[:40]}, "colour", "not a decodable image"),
        ({"colour": None}, "colour", "required"),
        ({"colour": png_bytes(), "depth": eight_bit_png()}, "depth", "16-bit"),
        ({"colour": png_bytes(), "depth": depth_bytes(32, 24)}, "depth", "differs from the colour image"),
        ({"colour": png_bytes(), "depth": b"garbage"}, "depth", "not a decodable image"),
        ({"colour": png_bytes(), "intrinsics": intrinsics_json(640, 480)}, "intrinsics.width", "64 px wide"),
        (
            {"colour": png_bytes(), "intrinsics": '{"fx": 60, "fy": 60, "cx": 500, "cy": 24}'},
            "intrinsics.cx",
            "outside",
        ),
        (
            {"colour": png_bytes(), "intrinsics": '{"fx": -1, "fy": 60, "cx": 30, "cy": 24}'},
            "intrinsics.fx",
            "greater than 0",
        ),
        ({"colour": png_bytes(), "intrinsics": '{"fx": 60'}, "intrinsics", "malformed JSON"),
        (
            {"colour": png_bytes(), "T_world_cam": "[[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"},
            "T_world_cam",
            "orthonormal",
        ),
        ({"colour": png_bytes(), "T_world_cam": "[[1,0,0,0],[0,1,0,0],[0,0,1,0]]"}, "T_world_cam", "4 × 4"),
        (
            {"colour": png_bytes(), "T_world_cam": "[[-1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]"},
            "T_world_cam",
            "reflection",
        ),
        ({"colour": png_bytes(), "scene_id": 999}, "scene_id", "does not exist"),
    ],
)
def test_bad_view_uploads(admin: Api, catalog: Catalog, kwargs: dict[str, object], field: str, needle: str) -> None:
    before = view_count(admin)
    kwargs = dict(kwargs)
    colour = kwargs.pop("colour")
    depth = kwargs.pop("depth", None)
    answer = upload(admin, catalog, colour, depth, **kwargs)  # type: ignore[arg-type]
    assert answer.status_code == 422, answer.text
    assert answer.json()["errors"][0]["field"] == field
    assert needle in answer.json()["detail"]
    assert view_count(admin) == before


def test_oversized_upload_is_refused(admin: Api, catalog: Catalog) -> None:
    big = b"\0" * (5 * 1024 * 1024)  # the test settings allow 4 MiB
    answer = upload(admin, catalog, big)
    assert answer.status_code == 413
    assert answer.json()["errors"][0]["field"] == "body"
    assert "4 MiB" in answer.json()["detail"]
    assert view_count(admin) == 1


def test_bad_product_fields(admin: Api) -> None:
    size = admin.post(
        "/api/v1/products", json={"slug": "x", "shape": "box", "brand_text": "X", "size_mm": {"radius": 3, "height": 4}}
    )
    assert size.status_code == 422 and size.json()["errors"][0]["field"] == "size_mm"
    neg = admin.post(
        "/api/v1/products",
        json={"slug": "x", "shape": "box", "brand_text": "X", "size_mm": {"width": 1, "depth": -2, "height": 4}},
    )
    assert neg.json()["errors"][0]["field"] == "size_mm.depth"
    face = admin.post(
        "/api/v1/products",
        json={
            "slug": "x",
            "shape": "cylinder",
            "brand_text": "X",
            "size_mm": {"radius": 3, "height": 4},
            "brand_region": {"face": "front", "u0": 0, "v0": 0, "u1": 1, "v1": 1},
        },
    )
    assert face.json()["errors"][0]["field"] == "brand_region.face"
    slug = admin.post("/api/v1/products", json={"slug": "Bad Slug!", "shape": "box", "brand_text": "X", "size_mm": {}})
    assert slug.status_code == 422 and slug.json()["errors"][0]["field"] == "slug"
    assert admin.get("/api/v1/products").json()["count"] == 0


def test_bad_scene_object_references(admin: Api, catalog: Catalog) -> None:
    answer = admin.post(
        "/api/v1/scenes",
        json={
            "dataset_id": catalog.dataset_id,
            "name": "s2",
            "environment": "real",
            "objects": [{"product_id": 77, "instance": 1}],
        },
    )
    assert answer.status_code == 422 and answer.json()["errors"][0]["field"] == "objects[0].product_id"
    pose = admin.post(
        "/api/v1/scenes",
        json={
            "dataset_id": catalog.dataset_id,
            "name": "s2",
            "environment": "real",
            "objects": [
                {
                    "product_id": catalog.product_id,
                    "instance": 1,
                    "T_world_obj": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]],
                }
            ],
        },
    )
    assert pose.json()["errors"][0]["field"] == "objects[0].T_world_obj[3]"
    unknown = admin.post("/api/v1/scenes", json={"dataset_id": 999, "name": "s2", "environment": "real"})
    assert unknown.json()["errors"][0]["field"] == "dataset_id"
    assert admin.get("/api/v1/scenes").json()["count"] == 1


def test_numbers_beyond_the_database_answer_422_not_500(annotator: Api, catalog: Catalog) -> None:
    huge = 99999999999999999999
    for url in (f"/api/v1/views/{huge}", f"/api/v1/labels/{huge}", f"/api/v1/views?dataset_id={huge}"):
        answer = annotator.get(url)
        assert answer.status_code in (404, 422), (url, answer.status_code, answer.text)
    for big in (2**31, 2**63):  # past PostgreSQL's integer, past SQLite's
        answer = annotator.get(f"/api/v1/views/{big}")
        assert answer.status_code in (404, 422), (big, answer.text)
        patched = annotator.patch(f"/api/v1/labels/{big}", json={"revision": 1, "instance": 2})
        assert patched.status_code in (404, 422), (big, patched.text)
