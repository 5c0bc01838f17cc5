"""API tokens: optional expiry, a list without secrets, revocation one by one (issue 14); admins cannot lock
themselves out."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from fastapi.testclient import TestClient
from sqlalchemy import update

from server.db.engine import Database
from server.db.models import AuthToken
from tests.conftest import Api, Tokens


def _me(client: TestClient, token: str) -> int:
    return client.get("/api/v1/users/me", headers=Tokens.header(token)).status_code


def test_a_token_with_an_expiry_works_until_then_and_is_refused_after(
    annotator: Api, client: TestClient, database: Database
) -> None:
    made = annotator.post("/api/v1/users/me/tokens", params={"label": "capture cell", "expires_days": 30})
    assert made.status_code == 201, made.text
    body = made.json()
    expires = datetime.fromisoformat(body["expires_at"])
    assert timedelta(days=29.9) < expires - datetime.now(UTC) <= timedelta(days=30)
    assert body["label"] == "capture cell" and body["expired"] is False
    assert _me(client, body["token"]) == 200
    with database.write_session() as session:  # a month later
        session.execute(
            update(AuthToken).where(AuthToken.id == body["id"]).values(expires_at=datetime.now(UTC) - timedelta(1))
        )
        session.commit()
    refused = client.get("/api/v1/users/me", headers=Tokens.header(body["token"]))
    assert refused.status_code == 401
    assert "expired" in refused.json()["detail"] and "API token" in refused.json()["detail"]
    assert refused.headers["www-authenticate"] == "Bearer"
    listed = {t["id"]: t for t in annotator.get("/api/v1/users/me/tokens").json()}
    assert listed[body["id"]]["expired"] is True


def test_a_token_without_expiry_never_expires(annotator: Api) -> None:
    body = annotator.post("/api/v1/users/me/tokens", params={"label": "forever"}).json()
    assert body["expires_at"] is None and body["expired"] is False


def test_bad_expiries_are_422(annotator: Api) -> None:
    for days in ("0", "-1", "3651", "soon"):
        answer = annotator.post("/api/v1/users/me/tokens", params={"expires_days": days})
        assert answer.status_code == 422 and answer.json()["errors"][0]["field"] == "expires_days", days
    assert len(annotator.get("/api/v1/users/me/tokens").json()) == 1


def test_the_list_shows_ids_labels_and_times_never_secrets(annotator: Api, tokens: Tokens) -> None:
    made = annotator.post("/api/v1/users/me/tokens", params={"label": "ci"}).json()
    listed = annotator.get("/api/v1/users/me/tokens")
    assert listed.status_code == 200
    rows = listed.json()
    assert [t["label"] for t in rows] == ["created with the user", "ci"]
    assert set(rows[0]) == {"id", "label", "created_at", "expires_at", "last_used_at", "expired"}
    assert tokens.annotator not in listed.text and made["token"] not in listed.text
    assert rows[0]["last_used_at"] is not None  # the fixture's token made this very request
    assert rows[1]["last_used_at"] is None


def test_the_list_holds_only_your_own_api_tokens_not_sessions(annotator: Api, client: TestClient) -> None:
    assert client.post("/api/v1/auth/login", json={"name": "anna", "password": "anna-password"}).status_code == 200
    assert len(annotator.get("/api/v1/users/me/tokens").json()) == 1
    client.cookies.clear()
    other = client.get("/api/v1/users/me/tokens", headers=Tokens.header(annotator.headers["Authorization"][7:]))
    assert len(other.json()) == 1


def test_revoking_one_token_leaves_the_others(annotator: Api, client: TestClient, tokens: Tokens) -> None:
    first = annotator.post("/api/v1/users/me/tokens", params={"label": "a"}).json()
    second = annotator.post("/api/v1/users/me/tokens", params={"label": "b"}).json()
    answer = annotator.delete(f"/api/v1/users/me/tokens/{first['id']}")
    assert answer.status_code == 204
    assert _me(client, first["token"]) == 401
    assert _me(client, second["token"]) == 200 and _me(client, tokens.annotator) == 200
    assert [t["label"] for t in annotator.get("/api/v1/users/me/tokens").json()] == ["created with the user", "b"]
    again = annotator.delete(f"/api/v1/users/me/tokens/{first['id']}")
    assert again.status_code == 404


def test_nobody_revokes_or_lists_another_users_token_but_an_admin(
    annotator: Api, annotator2: Api, admin: Api, client: TestClient
) -> None:
    anna = annotator.get("/api/v1/users/me").json()["id"]
    made = annotator.post("/api/v1/users/me/tokens", params={"label": "mine"}).json()
    assert annotator2.delete(f"/api/v1/users/me/tokens/{made['id']}").status_code == 404  # not otto's: not found
    assert annotator2.delete(f"/api/v1/users/{anna}/tokens/{made['id']}").status_code == 403
    assert annotator2.get(f"/api/v1/users/{anna}/tokens").status_code == 403
    assert _me(client, made["token"]) == 200
    listed = admin.get(f"/api/v1/users/{anna}/tokens")
    assert [t["label"] for t in listed.json()] == ["created with the user", "mine"]
    assert made["token"] not in listed.text
    assert admin.delete(f"/api/v1/users/{anna}/tokens/{made['id']}").status_code == 204
    assert _me(client, made["token"]) == 401


def test_an_admin_cannot_deactivate_or_demote_themselves(admin: Api) -> None:
    me = admin.get("/api/v1/users/me").json()["id"]
    off = admin.patch(f"/api/v1/users/{me}", json={"active": False})
    assert off.status_code == 422 and off.json()["errors"][0]["field"] == "active"
    down = admin.patch(f"/api/v1/users/{me}", json={"role": "annotator"})
    assert down.status_code == 422 and down.json()["errors"][0]["field"] == "role"
    assert admin.get("/api/v1/users/me").json() | {} == admin.get("/api/v1/users/me").json()
    assert admin.get("/api/v1/users/me").json()["role"] == "admin"
    assert admin.patch(f"/api/v1/users/{me}", json={"password": "a-new-admin-pw"}).status_code == 200
