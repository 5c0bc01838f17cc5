"""Dataset schemas."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from server.db.enums import DatasetKind
from server.schemas.common import TEXT_MAX, InputModel, OrmModel
from server.schemas.names import SafeName


class DatasetCreate(InputModel):
    name: SafeName
    kind: DatasetKind
    description: str = Field(default="", max_length=TEXT_MAX)


class DatasetUpdate(InputModel):
    name: SafeName | None = None
    kind: DatasetKind | None = None
    description: str | None = Field(default=None, max_length=TEXT_MAX)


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
