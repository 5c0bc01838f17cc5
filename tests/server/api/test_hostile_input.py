"""Issue 14, "no 500 from input": names that would climb out of export folders, strings longer than their column,
infinite numbers, unknown page filters, oversized chunked uploads, Python reprs in messages. Each answers a 4xx
naming the field and stores nothing; the database tests run on SQLite and PostgreSQL alike."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator

import httpx
import pytest
from fastapi.testclient import TestClient

from server.settings import Settings
from tests.conftest import Api, Catalog, LiveServer, intrinsics_json, png_bytes

SAME_ORIGIN = {"Origin": "http://testserver"}
HOSTILE_NAMES = ["../../..", "a/b", "..", ".hidden", "trailing.", " lead", "tail ", "back\\slash", "nul", "x" * 101]


def _json(api: Api, method: str, url: str, raw: str):  # type: ignore[no-untyped-def]
    """Send ``raw`` as it is: ``json=`` would refuse to encode infinities, and a client can send ``1e999``."""
    headers = {**api.headers, "content-type": "application/json"}
    return api.client.request(method, url, content=raw.encode(), headers=headers)


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_unsafe_dataset_and_scene_names_are_refused(admin: Api, catalog: Catalog, name: str) -> None:
    created = admin.post("/api/v1/datasets", json={"name": name, "kind": "other"})
    assert created.status_code == 422, created.text
    assert created.json()["errors"][0]["field"] == "name"
    renamed = admin.patch(f"/api/v1/datasets/{catalog.dataset_id}", json={"name": name})
    assert renamed.status_code == 422 and renamed.json()["errors"][0]["field"] == "name"
    scene = admin.post("/api/v1/scenes", json={"dataset_id": catalog.dataset_id, "name": name, "environment": "real"})
    assert scene.status_code == 422 and scene.json()["errors"][0]["field"] == "name"
    moved = admin.patch(f"/api/v1/scenes/{catalog.scene_id}", json={"name": name})
    assert moved.status_code == 422 and moved.json()["errors"][0]["field"] == "name"
    assert [d["name"] for d in admin.get("/api/v1/datasets").json()["data"]] == ["train"]
    assert [s["name"] for s in admin.get("/api/v1/scenes").json()["data"]] == ["s1"]


def test_the_name_message_says_what_is_wrong_without_python_prefixes(admin: Api) -> None:
    answer = admin.post("/api/v1/datasets", json={"name": "../../..", "kind": "other"})
    message = answer.json()["errors"][0]["message"]
    assert "'/'" in message and "letters" in message
    assert not message.startswith("Value error")


def test_safe_names_with_spaces_dots_and_dashes_are_kept(admin: Api, catalog: Catalog) -> None:
    made = admin.post("/api/v1/datasets", json={"name": "Shelf 2 - run_3.b", "kind": "other"})
    assert made.status_code == 201 and made.json()["name"] == "Shelf 2 - run_3.b"
    scene = admin.post(
        "/api/v1/scenes", json={"dataset_id": catalog.dataset_id, "name": "x" * 100, "environment": "real"}
    )
    assert scene.status_code == 201, scene.text


# Every free-text field of every input, one character past its column (or its bound for TEXT columns).
LONG_STRINGS = [
    ("POST", "/api/v1/users/me/tokens?label=" + "t" * 129, None, "label"),
    ("POST", "/api/v1/datasets", {"name": "d", "kind": "other", "description": "x" * 10_001}, "description"),
    ("POST", "/api/v1/users", {"name": "u" * 65, "role": "annotator"}, "name"),
    ("POST", "/api/v1/users", {"name": "u", "role": "annotator", "password": "p" * 257}, "password"),
    ("POST", "/api/v1/auth/login", {"name": "n" * 65, "password": "x"}, "name"),
    (
        "POST",
        "/api/v1/products",
        {"slug": "p", "shape": "box", "brand_text": "B" * 129, "size_mm": {"width": 1, "depth": 1, "height": 1}},
        "brand_text",
    ),
    (
        "POST",
        "/api/v1/products",
        {
            "slug": "p",
            "shape": "box",
            "brand_text": "B",
            "size_mm": {"width": 1, "depth": 1, "height": 1},
            "brand_region": {"face": "f" * 17, "u0": 0, "v0": 0, "u1": 1, "v1": 1},
        },
        "brand_region.face",
    ),
    ("POST", "/api/v1/prelabel/train", {"dataset_id": 1, "name": "m" * 129}, "name"),
    ("POST", "/api/v1/exports", {"format": "f" * 17, "dataset_id": 1}, "format"),
    ("POST", "/api/v1/exports", {"format": "coco", "dataset_id": 1, "split": "s" * 201}, "split"),
]


@pytest.mark.parametrize(("method", "url", "body", "field"), LONG_STRINGS, ids=[f"{c[3]}:{c[1]}" for c in LONG_STRINGS])
def test_strings_longer_than_their_column_are_422_on_every_backend(
    admin: Api, catalog: Catalog, method: str, url: str, body: object, field: str
) -> None:
    before = {name: admin.get(f"/api/v1/{name}").json()["count"] for name in ("datasets", "users", "products")}
    answer = admin.client.request(method, url, json=body, headers=admin.headers)
    assert answer.status_code == 422, answer.text
    assert answer.json()["errors"][0]["field"] == field
    assert "at most" in answer.json()["errors"][0]["message"]
    after = {name: admin.get(f"/api/v1/{name}").json()["count"] for name in ("datasets", "users", "products")}
    assert after == before
    assert len(admin.get("/api/v1/users/me/tokens").json()) == 1


def test_a_review_comment_and_an_augmentation_past_their_bound_are_422(admin: Api, catalog: Catalog) -> None:
    revision = admin.get(f"/api/v1/views/{catalog.view_id}/labels").json()["labels_revision"]
    review = admin.post(
        f"/api/v1/views/{catalog.view_id}/review",
        json={"status": "accepted", "comment": "c" * 4001, "labels_revision": revision},
    )
    assert review.status_code == 422 and review.json()["errors"][0]["field"] == "comment"
    view = admin.post(
        "/api/v1/views",
        data={"scene_id": catalog.scene_id, "index": 1, "intrinsics": intrinsics_json(), "augmentation": "a" * 33},
        files={"colour": ("c.png", png_bytes(), "image/png")},
    )
    assert view.status_code == 422 and view.json()["errors"][0]["field"] == "augmentation"
    assert admin.get("/api/v1/views").json()["count"] == 1


INFINITE = ["1e999", "-1e999", "Infinity", "NaN"]


@pytest.mark.parametrize("number", INFINITE)
def test_infinite_numbers_are_refused_not_stored_as_null(admin: Api, catalog: Catalog, number: str) -> None:
    size = (
        '{"slug": "inf", "shape": "box", "brand_text": "B", '
        f'"size_mm": {{"width": {number}, "depth": 1, "height": 1}}}}'
    )
    answer = _json(admin, "POST", "/api/v1/products", size)
    assert answer.status_code == 422, answer.text
    assert answer.json()["errors"][0]["field"] == "size_mm.width"
    assert "finite" in answer.json()["errors"][0]["message"]
    assert admin.get("/api/v1/products").json()["count"] == 1

    matrix = f"[[{number}, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]"
    pose = f'{{"objects": [{{"product_id": {catalog.product_id}, "instance": 1, "T_world_obj": {matrix}}}]}}'
    moved = _json(admin, "PATCH", f"/api/v1/scenes/{catalog.scene_id}", pose)
    assert moved.status_code == 422 and moved.json()["errors"][0]["field"] == "objects[0].T_world_obj[0][0]"
    assert admin.get(f"/api/v1/scenes/{catalog.scene_id}").json()["objects"][0]["T_world_obj"] is None

    region = f'{{"brand_region": {{"face": "front", "u0": 0, "v0": 0, "u1": {number}, "v1": 1}}}}'
    regioned = _json(admin, "PATCH", f"/api/v1/products/{catalog.product_id}", region)
    assert regioned.status_code == 422 and regioned.json()["errors"][0]["field"].startswith("brand_region")

    intrinsics = f'{{"intrinsics": {{"fx": {number}, "fy": 60, "cx": 32, "cy": 24}}}}'
    view = _json(admin, "PATCH", f"/api/v1/views/{catalog.view_id}", intrinsics)
    assert view.status_code == 422 and view.json()["errors"][0]["field"] == "intrinsics.fx"
    assert admin.get(f"/api/v1/views/{catalog.view_id}").json()["intrinsics"]["fx"] == 60

    label = (
        f'{{"view_id": {catalog.view_id}, "kind": "object", "polygon": [[[1, 1], [9, 1], [9, 9]]], '
        f'"visible_fraction": {number}}}'
    )
    labelled = _json(admin, "POST", "/api/v1/labels", label)
    assert labelled.status_code == 422 and labelled.json()["errors"][0]["field"] == "visible_fraction"
    assert admin.get("/api/v1/labels").json()["count"] == 0


def test_an_infinite_camera_pose_in_a_view_upload_is_refused(admin: Api, catalog: Catalog) -> None:
    pose = json.dumps([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]).replace(
        "[1, 0, 0, 0]", "[1e999, 0, 0, 0]"
    )
    answer = admin.post(
        "/api/v1/views",
        data={"scene_id": catalog.scene_id, "index": 1, "intrinsics": intrinsics_json(), "T_world_cam": pose},
        files={"colour": ("c.png", png_bytes(), "image/png")},
    )
    assert answer.status_code == 422, answer.text
    assert answer.json()["errors"][0]["field"] == "T_world_cam[0][0]"
    assert admin.get("/api/v1/views").json()["count"] == 1


def test_an_infinite_token_expiry_is_refused(admin: Api) -> None:
    answer = admin.post("/api/v1/users/me/tokens", params={"label": "x", "expires_days": "1e999"})
    assert answer.status_code == 422 and answer.json()["errors"][0]["field"] == "expires_days"


def test_numbers_past_32_bits_in_seeds_are_422(admin: Api, catalog: Catalog) -> None:
    big = 2**31
    scene = admin.patch(f"/api/v1/scenes/{catalog.scene_id}", json={"seed": big})
    assert scene.status_code == 422 and scene.json()["errors"][0]["field"] == "seed"
    train = admin.post("/api/v1/prelabel/train", json={"dataset_id": catalog.dataset_id, "seed": 2**64})
    assert train.status_code == 422 and train.json()["errors"][0]["field"] == "seed"
    export = admin.post("/api/v1/exports", json={"format": "coco", "dataset_id": catalog.dataset_id, "seed": 2**64})
    assert export.status_code == 422 and export.json()["errors"][0]["field"] == "seed"
    assert admin.get("/api/v1/jobs").json()["count"] == 0


@pytest.fixture
def admin_cookie(client: TestClient) -> Iterator[TestClient]:
    assert client.post("/login", data={"name": "admin", "password": "admin-password"}).status_code == 200
    yield client


@pytest.mark.parametrize(
    ("query", "field"),
    [
        ("subset=bogus", "subset"),
        ("environment=moon", "environment"),
        ("kind=logo", "kind"),
        ("state=finished", "state"),
        ("product=no-such-product", "product"),
        ("scene=no-such-scene", "scene"),
    ],
)
def test_unknown_filter_values_on_the_dataset_page_are_400(
    admin_cookie: TestClient, catalog: Catalog, query: str, field: str
) -> None:
    answer = admin_cookie.get(f"/datasets/{catalog.dataset_id}?{query}")
    assert answer.status_code == 400, answer.text[:300]
    assert f"{field}: unknown value" in answer.text
    assert "text/html" in answer.headers["content-type"]


def test_known_filter_values_on_the_dataset_page_still_work(admin_cookie: TestClient, catalog: Catalog) -> None:
    query = "subset=single-1&environment=real&kind=&state=unlabelled&product=aurora&scene=s1"
    answer = admin_cookie.get(f"/datasets/{catalog.dataset_id}?{query}")
    assert answer.status_code == 200


def test_a_markup_filter_value_is_shown_as_text(admin_cookie: TestClient, catalog: Catalog) -> None:
    answer = admin_cookie.get(f"/datasets/{catalog.dataset_id}", params={"scene": "<script>alert(1)</script>"})
    assert answer.status_code == 400
    assert "<script>alert(1)" not in answer.text and "&lt;script&gt;" in answer.text


def _chunks(head: bytes, size: int, tail: bytes, chunk: int = 64 * 1024) -> Iterator[bytes]:
    yield head
    for _ in range(0, size, chunk):
        yield b"x" * chunk
    yield tail


MULTIPART_HEAD = (
    b'--cut\r\nContent-Disposition: form-data; name="colour"; filename="c.png"\r\nContent-Type: image/png\r\n\r\n'
)


@pytest.mark.live
@pytest.mark.parametrize(
    ("method", "path", "content_type", "head", "tail"),
    [
        ("POST", "/api/v1/views", "multipart/form-data; boundary=cut", MULTIPART_HEAD, b"\r\n--cut--\r\n"),
        ("POST", "/api/v1/labels", "application/json", b'{"polygon": "', b'"}'),
    ],
)
def test_an_oversized_chunked_upload_is_413(
    live_server: LiveServer,
    settings: Settings,
    tokens: object,
    method: str,
    path: str,
    content_type: str,
    head: bytes,
    tail: bytes,
) -> None:
    """No Content-Length (Transfer-Encoding: chunked), 3 × the 4 MiB cap of the test settings: refused with 413
    (the old code answered 400, FastAPI's answer to the body read that the cap cut short), nothing stored."""
    from tests.conftest import Tokens

    assert isinstance(tokens, Tokens)
    body = _chunks(head, 3 * settings.max_upload_bytes, tail)
    headers = {**Tokens.header(tokens.admin), "content-type": content_type}
    with httpx.Client(base_url=live_server.url, timeout=60) as http:
        answer = http.request(method, path, content=body, headers=headers)
        assert answer.status_code == 413, answer.text
        assert answer.json()["errors"] == [{"field": "body", "message": "larger than 4 MiB"}]
        assert "content-length" not in answer.request.headers
        assert answer.request.headers["transfer-encoding"] == "chunked"
        assert http.get("/api/v1/views", headers=Tokens.header(tokens.admin)).json()["count"] == 0


REPR = re.compile(r"<[A-Za-z_.]+: |Decimal\(|\{'[a-z_]+': |\bValue error, |\bAssertion failed, ")


def test_error_messages_hold_no_python_reprs(admin: Api, catalog: Catalog) -> None:
    bad = [
        admin.post("/api/v1/datasets", json={"name": "a/b", "kind": "other"}),
        admin.post("/api/v1/datasets", json={"name": {"type": "x"}, "kind": "other"}),
        admin.post("/api/v1/labels", json={"view_id": catalog.view_id, "kind": "object", "polygon": {"type": 1}}),
        admin.post(
            "/api/v1/labels",
            json={"view_id": catalog.view_id, "kind": "object", "polygon": [[[1, 1], [9, 1], {"type": 1}]]},
        ),
        admin.patch(f"/api/v1/scenes/{catalog.scene_id}", json={"objects": [{"product_id": 1, "instance": "x"}]}),
        admin.patch(
            f"/api/v1/scenes/{catalog.scene_id}",
            json={"objects": [{"product_id": catalog.product_id, "instance": 1, "T_world_obj": [[{"type": 1}]]}]},
        ),
        admin.patch(f"/api/v1/products/{catalog.product_id}", json={"T_brand_grasp": [[{"type": 1}]]}),
        admin.patch(f"/api/v1/views/{catalog.view_id}", json={"T_world_cam": [[{"a": 1}, 0, 0, 0]]}),
        admin.post("/api/v1/prelabel/train", json={"dataset_id": catalog.dataset_id, "kind": "logo"}),
        admin.post("/api/v1/exports", json={"format": "coco", "dataset_id": catalog.dataset_id, "kinds": ["x"]}),
    ]
    for answer in bad:
        assert 400 <= answer.status_code < 500, answer.text
        text = answer.text
        assert not REPR.search(text), text


def test_one_save_of_a_views_labels_is_held_to_a_vertex_budget(admin: Api, catalog: Catalog) -> None:
    """Found by an attacker's review: 370 labels of 10,000 vertices in one PUT kept the server busy for 20 s."""
    from server.settings import get_settings

    budget = get_settings().max_request_vertices
    square = [[[10, 10], [20, 10], [20, 20], [10, 20]]]
    per_label = 1 + 1 + 4  # brackets: the polygon, its part, its points
    labels = [{"kind": "object", "polygon": square} for _ in range(budget // per_label + 1)]
    current = admin.get(f"/api/v1/views/{catalog.view_id}/labels").json()["labels_revision"]
    for method, body in (
        ("PUT", {"labels_revision": current, "labels": labels}),
        ("PATCH", {"labels_revision": current, "create": labels}),
    ):
        answer = admin.client.request(
            method, f"/api/v1/views/{catalog.view_id}/labels", json=body, headers=admin.headers
        )
        assert answer.status_code == 422, (method, answer.text[:200])
        assert answer.json()["errors"][0]["field"] == "labels" and "TEXTPNP_MAX_REQUEST_VERTICES" in answer.text
    fits = admin.put(
        f"/api/v1/views/{catalog.view_id}/labels", json={"labels_revision": current, "labels": labels[:100]}
    )
    assert fits.status_code == 200, fits.text[:200]


def test_a_product_search_finds_percent_and_underscore_as_typed(admin: Api) -> None:
    for slug, brand in (("plain", "PLAIN"), ("fifty", "50% OFF")):
        body = {"slug": slug, "shape": "box", "brand_text": brand, "size_mm": {"width": 1, "depth": 1, "height": 1}}
        assert admin.post("/api/v1/products", json=body).status_code == 201
    found = {p["slug"] for p in admin.get("/api/v1/products", params={"q": "%"}).json()["data"]}
    assert found == {"fifty"}
    assert admin.get("/api/v1/products", params={"q": "_"}).json()["data"] == []
