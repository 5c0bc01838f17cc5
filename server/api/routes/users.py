from __future__ import annotations

from datetime import timedelta

from fastapi import APIRouter, Request, Response
from pydantic import BaseModel

from server.api.deps import (
    SESSION_COOKIE,
    AdminUser,
    CurrentUser,
    Limit,
    Offset,
    SessionDep,
    SettingsDep,
    client_address,
    credentials,
    login_limits,
)
from server.schemas.common import Page
from server.schemas.users import TokenOut, UserCreate, UserCreated, UserOut, UserUpdate
from server.services import users as svc

router = APIRouter(tags=["users"])


class LoginIn(BaseModel):
    name: str
    password: str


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


@router.post("/users/me/tokens", response_model=TokenOut, status_code=201)
def new_token(session: SessionDep, user: CurrentUser, label: str = "") -> TokenOut:
    """Issue another API token for yourself; it is shown only in this answer."""
    return TokenOut(token=svc.issue_api_token(session, user, label))


@router.get("/users", response_model=Page[UserOut])
def list_users(session: SessionDep, _: AdminUser, offset: Offset = 0, limit: Limit = 100) -> Page[UserOut]:
    rows, count = svc.list_users(session, offset, limit)
    return Page(data=[UserOut.model_validate(u) for u in rows], count=count)


@router.post("/users", response_model=UserCreated, status_code=201)
def create_user(data: UserCreate, session: SessionDep, _: AdminUser) -> UserCreated:
    created = svc.create_user(session, data)
    return UserCreated(user=UserOut.model_validate(created.user), token=created.token, password=created.password)


@router.patch("/users/{user_id}", response_model=UserOut)
def update_user(user_id: int, data: UserUpdate, request: Request, session: SessionDep, _: AdminUser) -> UserOut:
    """Change a user; a new password ends their browser sessions (except the one making the change)."""
    return UserOut.model_validate(svc.update_user(session, user_id, data, keep_token=credentials(request)))
