"""Server-rendered pages of the browser UI: login, logout, the dataset overview and the placement trials."""

from __future__ import annotations

import json
from datetime import timedelta
from pathlib import Path
from typing import Annotated
from urllib.parse import quote

from fastapi import APIRouter, Form, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates

import web
from server.api.deps import SESSION_COOKIE, SessionDep, SessionRoute, SettingsDep, client_address, login_limits
from server.api.routes.users import set_session_cookie
from server.db.models import User
from server.services import datasets as dataset_svc
from server.services import trials_report, trials_report_formats, trials_store, trials_views
from server.services import users as user_svc
from server.services.errors import InvalidInput, TooManyRequests, Unauthenticated

router = APIRouter(include_in_schema=False, route_class=SessionRoute)
templates = Jinja2Templates(directory=Path(web.__file__).parent / "templates")


def page_json(data: object) -> str:
    """``data`` as JSON safe inside an HTML ``<script type="application/json">``: ``<``, ``>`` and ``&`` become
    ``\\u003c`` … so no string in it (a product named ``</script>``, a comment ``<!--<script>``) can end the element
    or switch the HTML parser into a script state; JSON.parse reads the same values back."""
    text = json.dumps(data)
    for char, escaped in (("<", "\\u003c"), (">", "\\u003e"), ("&", "\\u0026")):  # json.dumps escapes the rest
        text = text.replace(char, escaped)
    return text


@router.get("/docs", response_class=HTMLResponse)
def api_docs(request: Request) -> Response:
    """The interactive API reference, from local Swagger UI files (works offline, no inline script)."""
    return templates.TemplateResponse(request, "docs.html", {"openapi_url": request.app.openapi_url})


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
        token = user_svc.login(
            session,
            name,
            password,
            timedelta(days=settings.session_days),
            client_address(request),
            login_limits(settings),
        )
    except (Unauthenticated, TooManyRequests) as exc:
        context = {"next": _safe_next(next), "error": exc.message, "name": name}
        status = 429 if isinstance(exc, TooManyRequests) else 401
        return templates.TemplateResponse(request, "login.html", context, status_code=status)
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


@router.get("/trials", response_class=HTMLResponse)
def trials_page(
    request: Request,
    session: SessionDep,
    settings: SettingsDep,
    benchmark: str | None = None,
    perception: str | None = None,
    cell: str | None = None,
) -> Response:
    """Table III of a benchmark (the newest run's by default) with its intervals, the plot of baseline against
    active place success, and the trials with their state timelines and key frames (drawn by trials.js)."""
    user = page_user(request, session, settings)
    if user is None and not settings.public_read:
        return to_login(request)
    runs = trials_views.list_runs(session)
    benchmarks = trials_views.benchmark_names(session)
    context: dict[str, object] = {"user": user, "benchmarks": benchmarks, "perceptions": trials_store.PERCEPTIONS}
    chosen = benchmark or (runs[0].benchmark if runs else benchmarks[0] if benchmarks else None)
    if chosen is None:
        return templates.TemplateResponse(request, "trials.html", {**context, "table": None})
    try:
        if cell not in (None, "sim", "real"):
            raise InvalidInput("cell", f"'sim' or 'real', got {cell!r}")
        seen = perception or trials_report.default_perception(session, chosen)
        real = cell == "real"
        table = trials_report_formats.to_json(trials_report.trials_table(session, chosen, perception=seen, real=real))
    except InvalidInput as exc:
        error = {"user": user, "title": "Unknown choice", "message": exc.message, "back": "/trials"}
        return templates.TemplateResponse(request, "error.html", error, status_code=400)
    retried = [r for r in table["retries"] if r["failed"] or r["retried"]]
    context |= {"benchmark": chosen, "perception": seen, "table": table, "retried": retried, "cell": cell or "sim"}
    context["table_json"] = page_json(table)
    return templates.TemplateResponse(request, "trials.html", context)
