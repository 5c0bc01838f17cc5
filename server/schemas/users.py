"""User and token schemas."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from server.db.enums import Role
from server.schemas.common import InputModel, OrmModel

USER_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"


class UserCreate(InputModel):
    name: str = Field(min_length=1, max_length=64, pattern=USER_NAME_PATTERN)
    role: Role
    password: str | None = Field(default=None, min_length=8, max_length=256)


class UserUpdate(InputModel):
    role: Role | None = None
    active: bool | None = None
    password: str | None = Field(default=None, min_length=8, max_length=256)


class UserOut(OrmModel):
    id: int
    name: str
    role: Role
    active: bool
    created_at: datetime


class UserCreated(BaseModel):
    """Returned once, at creation: the only time the token (and a generated password) can be read."""

    user: UserOut
    token: str
    password: str


TOKEN_LABEL_MAX = 128  # auth_tokens.label is VARCHAR(128)
TOKEN_MAX_DAYS = 3650.0


class TokenInfo(OrmModel):
    """An API token as listed: never its secret (only its sha256 is stored). Times in UTC; ``expires_at`` null
    means it never expires; ``last_used_at`` is its last write request, to the nearest 10 minutes."""

    id: int
    label: str
    created_at: datetime
    expires_at: datetime | None
    last_used_at: datetime | None
    expired: bool


class TokenOut(TokenInfo):
    """A new API token: ``token`` is its secret, shown only in this answer."""

    token: str
