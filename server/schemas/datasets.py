"""Dataset schemas."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from server.db.enums import DatasetKind
from server.schemas.common import OrmModel

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9 _.-]{0,127}$"


class DatasetCreate(BaseModel):
    name: str = Field(pattern=NAME_PATTERN)
    kind: DatasetKind
    description: str = ""


class DatasetUpdate(BaseModel):
    name: str | None = Field(default=None, pattern=NAME_PATTERN)
    kind: DatasetKind | None = None
    description: str | None = None


class DatasetOut(OrmModel):
    id: int
    name: str
    kind: DatasetKind
    description: str
    created_at: datetime


class DatasetStats(BaseModel):
    """Counts shown on the browse page: views, labels by kind and the share of reviewed views."""

    dataset_id: int
    scenes: int
    views: int
    labels: dict[str, int]
    reviewed_fraction: float
