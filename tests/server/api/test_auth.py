"""Authentication (tokens, browser sessions) and role checks."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

from server.api.app import create_app
from server.db.engine import Database
from server.settings import Settings
from tests.conftest import Api, Catalog, Tokens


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


SAME_ORIGIN = {"Origin": "http://testserver"}  # what a browser sends from this server's own pages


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
        "/api/v1/labels",
        json={"view_id": catalog.view_id, "kind": "object", "polygon": [[[1, 1], [9, 1], [9, 9]]]},
        headers=SAME_ORIGIN,
    )
    assert made.status_code == 201 and made.json()["author"] == "anna"
    index = client.get("/")
    assert index.status_code == 200 and "train" in index.text
    client.post("/logout", follow_redirects=False, headers=SAME_ORIGIN)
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


def test_a_cookie_write_from_another_origin_is_refused(client: TestClient, catalog: Catalog, tokens: Tokens) -> None:
    """A page on another port of the same host (same site for SameSite=Lax, another origin) cannot use the
    admin's cookie: not to upload, not to mint a token; a script with an API token is not asked."""
    assert client.post("/login", data={"name": "admin", "password": "admin-password"}).status_code == 200
    label = {"view_id": catalog.view_id, "kind": "object", "polygon": [[[1, 1], [9, 1], [9, 9]]]}
    for headers in ({"Origin": "http://testserver:8081"}, {"Referer": "http://evil.example/page"}, {}):
        answer = client.post("/api/v1/labels", json=label, headers=headers)
        assert answer.status_code == 403 and answer.json()["errors"][0]["field"] == "origin", headers
        minted = client.post("/api/v1/users/me/tokens", json={"label": "stolen"}, headers=headers)
        assert minted.status_code == 403, headers
    assert client.get("/api/v1/labels").json()["count"] == 0
    by_token = client.post(
        "/api/v1/labels", json=label, headers={**Tokens.header(tokens.annotator), "Origin": "http://x"}
    )
    assert by_token.status_code == 201
    same = client.post("/api/v1/labels", json=label, headers=SAME_ORIGIN)
    assert same.status_code == 201 and same.json()["author"] == "admin"
    forged_login = client.post(
        "/login", data={"name": "anna", "password": "anna-password"}, headers={"Origin": "http://evil.example"}
    )
    assert forged_login.status_code == 403
    credentials = {"name": "anna", "password": "anna-password"}
    opaque = [  # "Origin: null": a sandboxed frame, a data: page, a cross-origin redirect
        client.post("/login", data=credentials, headers={"Origin": "null"}),
        client.post("/api/v1/auth/login", json=credentials, headers={"Origin": "null"}),
    ]
    assert [(a.status_code, "Origin: null" in a.text) for a in opaque] == [(403, True), (403, True)]


def test_failed_logins_are_throttled_per_user_and_unknown_names_cost_a_password_check(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    from server.services import security

    def attempt(name: str, password: str) -> int:
        return client.post("/api/v1/auth/login", json={"name": name, "password": password}).status_code

    for _ in range(10):  # the default: 10 failures per name in 15 minutes
        assert attempt("anna", "wrong") == 401
    refused = client.post("/api/v1/auth/login", json={"name": "anna", "password": "anna-password"})
    assert refused.status_code == 429 and "too many failed logins" in refused.json()["detail"]
    assert int(refused.headers["retry-after"]) > 0
    assert attempt("rita", "rita-password") == 200  # another name is not throttled by anna's failures
    # an unknown name goes through the same scrypt check as a known one, so its answer takes as long
    checked: list[str] = []

    def counted(password: str, stored: str) -> bool:
        checked.append(stored)
        return security.verify_password(password, stored)

    monkeypatch.setattr("server.services.users.verify_password", counted)
    assert attempt("nobody-here", "wrong") == 401 and attempt("otto", "wrong") == 401
    assert len(checked) == 2 and all(stored.startswith("scrypt$") for stored in checked)


def test_a_new_password_ends_the_users_browser_sessions(client: TestClient, tokens: Tokens) -> None:
    assert client.post("/api/v1/auth/login", json={"name": "anna", "password": "anna-password"}).status_code == 200
    assert client.get("/api/v1/users/me").json()["name"] == "anna"
    anna = client.get("/api/v1/users/me").json()["id"]
    admin = Tokens.header(tokens.admin)
    changed = client.patch(f"/api/v1/users/{anna}", json={"password": "a-new-secret-1"}, headers=admin)
    assert changed.status_code == 200, changed.text
    client.headers.pop("Authorization", None)
    assert client.get("/api/v1/users/me").status_code == 401  # the old session is over
    assert client.get("/api/v1/users/me", headers=Tokens.header(tokens.annotator)).status_code == 200  # tokens stay


def test_only_the_jobs_owner_or_an_admin_cancels_it(
    annotator: Api, annotator2: Api, admin: Api, catalog: Catalog
) -> None:
    started = annotator.post("/api/v1/exports", json={"format": "coco", "dataset_id": catalog.dataset_id})
    assert started.status_code in (200, 201, 202), started.text
    job = started.json()["id"] if "id" in started.json() else started.json()["job_id"]
    other = annotator2.post(f"/api/v1/jobs/{job}/cancel")
    assert other.status_code == 403 and "started by someone else" in other.json()["detail"]
    for who in (annotator, admin):
        answer = who.post(f"/api/v1/jobs/{job}/cancel")
        assert answer.status_code in (200, 409), answer.text  # 409: it had finished already
