"""Server-rendered pages of the browser UI: login, logout and the dataset overview."""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path
from typing import Annotated
from urllib.parse import quote

from fastapi import APIRouter, Form, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates

import web
from server.api.deps import SESSION_COOKIE, SessionDep, SettingsDep
from server.api.routes.users import set_session_cookie
from server.db.models import User
from server.services import datasets as dataset_svc
from server.services import users as user_svc
from server.services.errors import Unauthenticated

router = APIRouter(include_in_schema=False)
templates = Jinja2Templates(directory=Path(web.__file__).parent / "templates")


def _safe_next(target: str | None) -> str:
    # Only same-site paths: "//evil.example" and absolute URLs would turn the login into an open redirect.
    if not target or not target.startswith("/") or target.startswith("//"):
        return "/"
    return target


@router.get("/login", response_class=HTMLResponse)
def login_page(request: Request, next: str | None = None) -> Response:
    return templates.TemplateResponse(request, "login.html", {"next": _safe_next(next), "error": None})


@router.post("/login", response_class=HTMLResponse)
def login_submit(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    name: Annotated[str, Form()],
    password: Annotated[str, Form()],
    next: Annotated[str | None, Form()] = None,
) -> Response:
    try:
        token = user_svc.login(session, name, password, timedelta(days=settings.session_days))
    except Unauthenticated as exc:
        context = {"next": _safe_next(next), "error": exc.message, "name": name}
        return templates.TemplateResponse(request, "login.html", context, status_code=401)
    response = RedirectResponse(_safe_next(next), status_code=303)
    set_session_cookie(response, token, settings.session_days, settings.secure_cookies)
    return response


@router.post("/logout")
def logout(request: Request, session: SessionDep) -> Response:
    token = request.cookies.get(SESSION_COOKIE)
    if token:
        user_svc.logout(session, token)
    response = RedirectResponse("/login", status_code=303)
    response.delete_cookie(SESSION_COOKIE, path="/")
    return response


def page_user(request: Request, session: SessionDep, settings: SettingsDep) -> User | None:
    """The logged-in user of a page request (None for anonymous public reads)."""
    token = request.cookies.get(SESSION_COOKIE)
    return user_svc.user_for_token(session, token) if token else None


def to_login(request: Request) -> RedirectResponse:
    return RedirectResponse(
        f"/login?next={quote(request.url.path + ('?' + request.url.query if request.url.query else ''))}",
        status_code=303,
    )


@router.get("/", response_class=HTMLResponse)
def index(request: Request, session: SessionDep, settings: SettingsDep) -> Response:
    user = page_user(request, session, settings)
    if user is None and not settings.public_read:
        return to_login(request)
    datasets, _ = dataset_svc.list_datasets(session, 0, 1000)
    rows = [(d, dataset_svc.dataset_stats(session, d.id)) for d in datasets]
    return templates.TemplateResponse(request, "index.html", {"user": user, "rows": rows})
