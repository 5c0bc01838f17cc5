from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from pydantic import BaseModel, Field

from server.api.deps import (
    SESSION_COOKIE,
    AdminUser,
    CurrentUser,
    Limit,
    Offset,
    SessionDep,
    SessionRoute,
    SettingsDep,
    client_address,
    credentials,
    login_limits,
)
from server.db.models import AuthToken
from server.schemas.common import Page
from server.schemas.users import (
    TOKEN_LABEL_MAX,
    TOKEN_MAX_DAYS,
    TokenInfo,
    TokenOut,
    UserCreate,
    UserCreated,
    UserOut,
    UserUpdate,
)
from server.services import users as svc

router = APIRouter(tags=["users"], route_class=SessionRoute)


class LoginIn(BaseModel):
    name: str = Field(max_length=64)
    password: str = Field(max_length=256)


def _utc(when: datetime | None) -> datetime | None:
    # SQLite hands timestamps back without their zone; they were written in UTC
    return when.replace(tzinfo=UTC) if when is not None and when.tzinfo is None else when


def token_info(row: AuthToken) -> TokenInfo:
    return TokenInfo(
        id=row.id,
        label=row.label,
        created_at=_utc(row.created_at) or row.created_at,
        expires_at=_utc(row.expires_at),
        last_used_at=_utc(row.last_used_at),
        expired=svc.is_expired(row, datetime.now(UTC)),
    )


def set_session_cookie(response: Response, token: str, days: float, secure: bool) -> None:
    response.set_cookie(
        SESSION_COOKIE,
        token,
        max_age=int(days * 86400),
        httponly=True,
        samesite="lax",
        secure=secure,
        path="/",
    )


@router.post("/auth/login", response_model=UserOut)
def login(data: LoginIn, request: Request, response: Response, session: SessionDep, settings: SettingsDep) -> UserOut:
    """Open a browser session: sets an HttpOnly cookie. Failed logins are throttled per name and per address
    (429 with Retry-After; ``TEXTPNP_LOGIN_FAILURES_PER_USER``, ``…_PER_ADDRESS``, ``TEXTPNP_LOGIN_WINDOW_MINUTES``)."""
    days = timedelta(days=settings.session_days)
    token = svc.login(session, data.name, data.password, days, client_address(request), login_limits(settings))
    set_session_cookie(response, token, settings.session_days, settings.secure_cookies)
    user = svc.user_for_token(session, token)
    return UserOut.model_validate(user)


@router.post("/auth/logout", status_code=204)
def logout(request: Request, response: Response, session: SessionDep) -> None:
    token = request.cookies.get(SESSION_COOKIE)
    if token:
        svc.logout(session, token)
    response.delete_cookie(SESSION_COOKIE, path="/")


@router.get("/users/me", response_model=UserOut)
def me(user: CurrentUser) -> UserOut:
    return UserOut.model_validate(user)


TokenLabel = Annotated[str, Query(max_length=TOKEN_LABEL_MAX, description="What the token is for.")]
ExpiresDays = Annotated[
    float | None,
    Query(gt=0, le=TOKEN_MAX_DAYS, allow_inf_nan=False, description="Days until it expires; never when left out."),
]


@router.post("/users/me/tokens", response_model=TokenOut, status_code=201)
def new_token(
    session: SessionDep, user: CurrentUser, label: TokenLabel = "", expires_days: ExpiresDays = None
) -> TokenOut:
    """Issue another API token for yourself, optionally expiring; its secret is shown only in this answer."""
    ttl = timedelta(days=expires_days) if expires_days is not None else None
    row, secret = svc.new_api_token(session, user, label, ttl)
    return TokenOut(**token_info(row).model_dump(), token=secret)


@router.get("/users/me/tokens", response_model=list[TokenInfo])
def my_tokens(session: SessionDep, user: CurrentUser) -> list[TokenInfo]:
    """Your API tokens (id, label, created, expires, last used; never the secret), oldest first."""
    return [token_info(row) for row in svc.list_api_tokens(session, user.id)]


@router.delete("/users/me/tokens/{token_id}", status_code=204)
def revoke_my_token(token_id: int, session: SessionDep, user: CurrentUser) -> None:
    """Revoke one of your API tokens; requests with it are refused (401) from now on."""
    svc.revoke_api_token(session, user.id, token_id)


@router.get("/users/{user_id}/tokens", response_model=list[TokenInfo])
def user_tokens(user_id: int, session: SessionDep, _: AdminUser) -> list[TokenInfo]:
    """A user's API tokens, for an admin (never the secrets)."""
    return [token_info(row) for row in svc.list_api_tokens(session, user_id)]


@router.delete("/users/{user_id}/tokens/{token_id}", status_code=204)
def revoke_user_token(user_id: int, token_id: int, session: SessionDep, _: AdminUser) -> None:
    """Revoke one API token of a user, for an admin."""
    svc.revoke_api_token(session, user_id, token_id)


@router.get("/users", response_model=Page[UserOut])
def list_users(session: SessionDep, _: AdminUser, offset: Offset = 0, limit: Limit = 100) -> Page[UserOut]:
    rows, count = svc.list_users(session, offset, limit)
    return Page(data=[UserOut.model_validate(u) for u in rows], count=count)


@router.post("/users", response_model=UserCreated, status_code=201)
def create_user(data: UserCreate, session: SessionDep, _: AdminUser) -> UserCreated:
    created = svc.create_user(session, data)
    return UserCreated(user=UserOut.model_validate(created.user), token=created.token, password=created.password)


@router.patch("/users/{user_id}", response_model=UserOut)
def update_user(user_id: int, data: UserUpdate, request: Request, session: SessionDep, admin: AdminUser) -> UserOut:
    """Change a user; a new password ends their browser sessions (except the one making the change). Admins
    cannot deactivate or demote themselves (422)."""
    updated = svc.update_user(session, user_id, data, keep_token=credentials(request), actor=admin)
    return UserOut.model_validate(updated)
