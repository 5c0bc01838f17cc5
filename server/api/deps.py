"""FastAPI dependencies: the request's session, the authenticated user, the blob store, settings."""

from __future__ import annotations

import functools
import inspect
from collections.abc import AsyncIterator, Callable
from datetime import UTC, datetime, timedelta
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Query, Request
from fastapi.routing import APIRoute
from sqlalchemy.orm import Session

from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import Role
from server.db.models import User
from server.services.queries import MAX_PAGE
from server.services.users import LoginLimits, record_token_use, require_role, token_row, use_needs_recording
from server.settings import Settings

SESSION_COOKIE = "textpnp_session"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def get_database(request: Request) -> Database:
    db: Database = request.app.state.db
    return db


async def get_session(request: Request) -> AsyncIterator[Session]:
    """A read session for safe methods, a write session (SQLite: BEGIN IMMEDIATE) otherwise.

    Closed when the route function returns (``scope="function"``), not after the answer has been sent: a write
    request that read after its commit (the saved labels it answers with) holds SQLite's write lock until its
    session ends, and with the default scope every other writer waited while that answer travelled to a slow
    client. Under 50 annotators the server stood still. Everything that depends on the session is
    function-scoped too (a request-scoped dependency cannot depend on a function-scoped one).

    An ``async`` generator, so that it is closed on the event loop the moment the route returns: a sync one is
    closed in a worker thread, and a request holding the write lock then waited for a free thread while every
    thread waited for the lock (the load bench's SQLite standstill). Creating and closing a session do not wait on
    anything (a rollback takes no lock)."""
    database = get_database(request)
    session = database.session(write=request.method not in SAFE_METHODS)
    session.info["database"] = database
    try:
        yield session
    finally:
        session.rollback()
        session.close()


class SessionRoute(APIRoute):
    """A route whose sync endpoint ends its session's read-only transaction as it returns, in its own thread.

    A write request that reads after its commit (the saved labels it answers with) holds SQLite's write lock;
    FastAPI then serialises the answer in another worker thread and only after that closes the session. With
    every thread taken by writers waiting for the lock, the holder waited for a thread for ever."""

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        if not inspect.iscoroutinefunction(endpoint):
            endpoint = _ending_read_only(endpoint)
        super().__init__(path, endpoint, **kwargs)


def _ending_read_only(endpoint: Callable[..., Any]) -> Callable[..., Any]:
    @functools.wraps(endpoint)  # FastAPI reads the endpoint's signature and annotations through __wrapped__
    def run(*args: Any, **kwargs: Any) -> Any:
        try:
            return endpoint(*args, **kwargs)
        finally:
            for value in kwargs.values():
                if isinstance(value, Session) and isinstance(db := value.info.get("database"), Database):
                    db.end_read_only(value)

    return run


def get_blobs(request: Request) -> BlobStore:
    blobs: BlobStore = request.app.state.blobs
    return blobs


def get_app_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


SessionDep = Annotated[Session, Depends(get_session, scope="function")]
BlobsDep = Annotated[BlobStore, Depends(get_blobs)]
SettingsDep = Annotated[Settings, Depends(get_app_settings)]


def credentials(request: Request) -> str | None:
    header = request.headers.get("authorization")
    if header:
        scheme, _, token = header.partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            raise HTTPException(401, "Authorization: expected 'Bearer <token>'")
        return token.strip()
    return request.cookies.get(SESSION_COOKIE)


def optional_user(request: Request, session: SessionDep) -> User | None:
    """The user of the request's API token or session cookie; 401 saying why for an unknown, revoked or expired
    one. An API token's last write is recorded as its last use (10-minute resolution)."""
    token = credentials(request)
    if token is None:
        return None
    row = token_row(session, token)
    user = row.user
    if request.method not in SAFE_METHODS:
        # A write request's lookup began its write transaction (SQLite: the write lock). It ends here, before the
        # route runs in another worker thread: holding the lock across that hop let every thread wait for it
        # while the holder waited for a thread. The token's last use (10-minute resolution) is committed with it.
        # On PostgreSQL a transaction that has only read holds no lock: it goes on into the route, which saves a
        # COMMIT, a BEGIN and the pool's ping of a second connection checkout on every write (the autosave).
        now = datetime.now(UTC)
        if use_needs_recording(row, now):
            record_token_use(session, row.id, now)
            session.commit()
        else:
            get_database(request).end_read_only(session)
    return user


async def current_user(user: Annotated[User | None, Depends(optional_user, scope="function")]) -> User:
    if user is None:
        raise HTTPException(
            401,
            "authentication required: send 'Authorization: Bearer <token>' or log in",
            {"WWW-Authenticate": "Bearer"},
        )
    return user


async def reader(
    user: Annotated[User | None, Depends(optional_user, scope="function")], settings: SettingsDep
) -> User | None:
    """Who reads: anyone when ``TEXTPNP_PUBLIC_READ=1``, else an authenticated user."""
    if user is None and not settings.public_read:
        raise HTTPException(
            401,
            "authentication required: send 'Authorization: Bearer <token>' or log in",
            {"WWW-Authenticate": "Bearer"},
        )
    return user


async def admin_user(user: Annotated[User, Depends(current_user, scope="function")]) -> User:
    require_role(user, Role.admin, "this action")
    return user


async def reviewer_user(user: Annotated[User, Depends(current_user, scope="function")]) -> User:
    require_role(user, Role.reviewer, "this action")
    return user


CurrentUser = Annotated[User, Depends(current_user, scope="function")]
AdminUser = Annotated[User, Depends(admin_user, scope="function")]
ReviewerUser = Annotated[User, Depends(reviewer_user, scope="function")]
Reader = Annotated[User | None, Depends(reader, scope="function")]

Offset = Annotated[int, Query(ge=0, description="Items to skip.")]
Limit = Annotated[int, Query(ge=1, le=MAX_PAGE, description="Items per page.")]


def login_limits(settings: Settings) -> LoginLimits:
    return LoginLimits(
        settings.login_failures_per_user,
        settings.login_failures_per_address,
        timedelta(minutes=settings.login_window_minutes),
    )


def client_address(request: Request) -> str:
    return request.client.host if request.client else ""
