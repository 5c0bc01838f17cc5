"""Schemas shared by every resource: pages and errors."""

from __future__ import annotations

from typing import Annotated, Any, Generic, TypeVar

from pydantic import BaseModel, ConfigDict, Field

T = TypeVar("T")

# Integer columns are 32-bit on PostgreSQL (and SQLite's 64-bit ones hold these too): numbers the database
# stores are bounded by this in the schemas, so that a bigger one is a 422 naming the field, not a 500.
INT32_MAX = 2_147_483_647
Seed = Annotated[int, Field(ge=0, le=INT32_MAX, description="Random seed, 0 to 2^31 - 1.")]
# Free text kept in TEXT columns: no database limit, but a request must not store megabytes in one field.
TEXT_MAX = 10_000


class InputModel(BaseModel):
    """Base of every request body: ``Infinity``, ``-Infinity`` and ``NaN`` (and ``1e999``, which JSON parsers
    read as infinity) are refused in every float field, nested ones included, instead of being stored as null."""

    model_config = ConfigDict(allow_inf_nan=False)


class Page(BaseModel, Generic[T]):
    """One page of a listing: ``count`` is the number of items matching the filters, over all pages."""

    data: list[T]
    count: int


class FieldError(BaseModel):
    field: str
    message: str


class ErrorBody(BaseModel):
    """Every error answer: ``detail`` for people, ``errors`` naming each field and its problem."""

    detail: str
    errors: list[FieldError] = []


class ConflictBody(ErrorBody):
    current: Any = None


class OrmModel(BaseModel):
    model_config = ConfigDict(from_attributes=True)
