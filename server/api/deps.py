"""FastAPI dependencies: the request's session, the authenticated user, the blob store, settings."""

from __future__ import annotations

from collections.abc import Iterator
from datetime import UTC, datetime, timedelta
from typing import Annotated

from fastapi import Depends, HTTPException, Query, Request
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


def get_session(request: Request) -> Iterator[Session]:
    """A read session for safe methods, a write session (SQLite: BEGIN IMMEDIATE) otherwise.

    Closed when the route function returns (``scope="function"``), not after the answer has been sent: a write
    request that read after its commit (the saved labels it answers with) holds SQLite's write lock until its
    session ends, and with the default scope every other writer waited while that answer travelled to a slow
    client. Under 50 annotators the server stood still. Everything that depends on the session is
    function-scoped too (a request-scoped dependency cannot depend on a function-scoped one)."""
    session = get_database(request).session(write=request.method not in SAFE_METHODS)
    try:
        yield session
    finally:
        session.rollback()
        session.close()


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
    now = datetime.now(UTC)
    # Recorded on writes only, in the request's own write transaction: a read recording it would need a write
    # session of its own and could wait behind a long writer (a training job) for the SQLite write lock.
    if request.method not in SAFE_METHODS and use_needs_recording(row, now):
        record_token_use(session, row.id, now)  # committed with the request's own write
    return row.user


def current_user(user: Annotated[User | None, Depends(optional_user, scope="function")]) -> User:
    if user is None:
        raise HTTPException(
            401,
            "authentication required: send 'Authorization: Bearer <token>' or log in",
            {"WWW-Authenticate": "Bearer"},
        )
    return user


def reader(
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


def admin_user(user: Annotated[User, Depends(current_user, scope="function")]) -> User:
    require_role(user, Role.admin, "this action")
    return user


def reviewer_user(user: Annotated[User, Depends(current_user, scope="function")]) -> User:
    require_role(user, Role.reviewer, "this action")
    return user


CurrentUser = Annotated[User, Depends(current_user, scope="function")]
AdminUser = Annotated[User, Depends(admin_user, scope="function")]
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
