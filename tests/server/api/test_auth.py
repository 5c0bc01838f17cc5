"""Authentication (tokens, browser sessions) and role checks."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from server.api.app import create_app
from server.db.engine import Database
from server.settings import Settings
from tests.conftest import Api, Catalog


def test_anonymous_cannot_read_or_write_by_default(anonymous: Api, catalog: Catalog) -> None:
    assert anonymous.get("/api/v1/views").status_code == 401
    write = anonymous.post("/api/v1/datasets", json={"name": "x", "kind": "other"})
    assert write.status_code == 401
    assert write.headers["www-authenticate"] == "Bearer"
    label = anonymous.post(
        "/api/v1/labels", json={"view_id": catalog.view_id, "kind": "object", "polygon": [[[1, 1], [9, 1], [9, 9]]]}
    )
    assert label.status_code == 401


def test_public_read_allows_reads_but_not_writes(settings: Settings, database: Database, catalog: Catalog) -> None:
    public = settings.model_copy(update={"public_read": True})
    with TestClient(create_app(public, database)) as client:
        assert client.get("/api/v1/views").json()["count"] == 1
        assert client.get(f"/api/v1/views/{catalog.view_id}/colour").status_code == 200
        assert client.post("/api/v1/datasets", json={"name": "x", "kind": "other"}).status_code == 401


def test_bad_tokens_are_refused(client: TestClient) -> None:
    assert client.get("/api/v1/users/me", headers={"Authorization": "Bearer tpnp_nope"}).status_code == 401
    assert client.get("/api/v1/users/me", headers={"Authorization": "Basic abc"}).status_code == 401


def test_annotator_cannot_delete_dataset_or_manage(annotator: Api, catalog: Catalog) -> None:
    answer = annotator.delete(f"/api/v1/datasets/{catalog.dataset_id}")
    assert answer.status_code == 403
    assert "admin" in answer.json()["detail"]
    assert annotator.get(f"/api/v1/datasets/{catalog.dataset_id}").status_code == 200
    assert (
        annotator.post(
            "/api/v1/products", json={"slug": "p", "shape": "box", "brand_text": "P", "size_mm": {}}
        ).status_code
        == 403
    )
    assert annotator.post("/api/v1/users", json={"name": "eve", "role": "admin"}).status_code == 403
    assert annotator.delete(f"/api/v1/views/{catalog.view_id}").status_code == 403


def test_reviewer_is_not_admin(reviewer: Api, catalog: Catalog) -> None:
    assert reviewer.delete(f"/api/v1/datasets/{catalog.dataset_id}").status_code == 403
    assert reviewer.get("/api/v1/users").status_code == 403


def test_admin_manages_users_and_deactivation_revokes_tokens(admin: Api, client: TestClient) -> None:
    created = admin.post("/api/v1/users", json={"name": "newbie", "role": "annotator"})
    assert created.status_code == 201
    body = created.json()
    assert len(body["password"]) >= 12 and body["token"].startswith("tpnp_")
    newbie = {"Authorization": f"Bearer {body['token']}"}
    assert client.get("/api/v1/users/me", headers=newbie).json()["name"] == "newbie"
    assert admin.post("/api/v1/users", json={"name": "newbie", "role": "admin"}).status_code == 409
    admin.patch(f"/api/v1/users/{body['user']['id']}", json={"active": False})
    assert client.get("/api/v1/users/me", headers=newbie).status_code == 401
    names = [u["name"] for u in admin.get("/api/v1/users").json()["data"]]
    assert names == ["admin", "rita", "anna", "otto", "newbie"]


def test_extra_api_token(annotator: Api, client: TestClient) -> None:
    token = annotator.post("/api/v1/users/me/tokens", params={"label": "capture cell"}).json()["token"]
    assert client.get("/api/v1/users/me", headers={"Authorization": f"Bearer {token}"}).json()["name"] == "anna"


def test_browser_login_sets_session_cookie_that_authorises_writes(client: TestClient, catalog: Catalog) -> None:
    page = client.get("/login")
    assert page.status_code == 200 and 'name="password"' in page.text
    wrong = client.post("/login", data={"name": "anna", "password": "nope"}, follow_redirects=False)
    assert wrong.status_code == 401 and "wrong user name or password" in wrong.text
    ok = client.post("/login", data={"name": "anna", "password": "anna-password", "next": "/"}, follow_redirects=False)
    assert ok.status_code == 303
    assert "textpnp_session" in ok.cookies
    cookie = ok.headers["set-cookie"].lower()
    assert "httponly" in cookie and "samesite=lax" in cookie
    assert client.get("/api/v1/users/me").json()["name"] == "anna"
    made = client.post(
        "/api/v1/labels", json={"view_id": catalog.view_id, "kind": "object", "polygon": [[[1, 1], [9, 1], [9, 9]]]}
    )
    assert made.status_code == 201 and made.json()["author"] == "anna"
    index = client.get("/")
    assert index.status_code == 200 and "train" in index.text
    client.post("/logout", follow_redirects=False)
    assert client.get("/api/v1/users/me").status_code == 401


@pytest.mark.parametrize("target", ["//evil.example/", "https://evil.example/"])
def test_login_does_not_redirect_off_site(client: TestClient, target: str) -> None:
    ok = client.post(
        "/login", data={"name": "anna", "password": "anna-password", "next": target}, follow_redirects=False
    )
    assert ok.headers["location"] == "/"


def test_json_login(client: TestClient) -> None:
    answer = client.post("/api/v1/auth/login", json={"name": "rita", "password": "rita-password"})
    assert answer.status_code == 200 and answer.json()["role"] == "reviewer"
    assert client.get("/api/v1/users/me").json()["name"] == "rita"
    assert client.post("/api/v1/auth/login", json={"name": "rita", "password": "x"}).status_code == 401


def test_index_redirects_to_login(client: TestClient) -> None:
    answer = client.get("/", follow_redirects=False)
    assert answer.status_code == 303 and answer.headers["location"].startswith("/login")
