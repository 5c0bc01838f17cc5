"""User and token schemas."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from server.db.enums import Role
from server.schemas.common import OrmModel

USER_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"


class UserCreate(BaseModel):
    name: str = Field(pattern=USER_NAME_PATTERN)
    role: Role
    password: str | None = Field(default=None, min_length=8, max_length=256)


class UserUpdate(BaseModel):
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


class TokenOut(BaseModel):
    token: str
