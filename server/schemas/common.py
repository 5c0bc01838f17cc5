"""Schemas shared by every resource: pages and errors."""

from __future__ import annotations

from typing import Any, Generic, TypeVar

from pydantic import BaseModel, ConfigDict

T = TypeVar("T")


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
