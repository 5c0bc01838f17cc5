"""Label schemas. Polygons are lists of parts, each a list of ``[x, y]`` pixel points (origin top-left).

Coordinates are typed loosely on purpose: the geometry validator checks them and names the exact point.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

from labeling.vocabulary import LabelKind, LabelSource, LabelStatus
from server.db.enums import HistoryAction

POLYGON_DOC = "Parts, each a list of [x, y] points in pixels (origin top-left); at least 3 points a part."
POLYGON_EXAMPLE = [[[100.0, 100.0], [300.0, 110.0], [298.0, 160.0], [98.0, 150.0]]]


class LabelFields(BaseModel):
    kind: LabelKind
    product_id: int | None = None
    instance: int = Field(default=0, ge=0, description="Groups labels of one object instance in the view.")
    polygon: list[Any] = Field(description=POLYGON_DOC, examples=[POLYGON_EXAMPLE])
    source: LabelSource = LabelSource.manual
    status: LabelStatus = LabelStatus.draft
    visible_fraction: float | None = Field(default=None, ge=0, le=1)
    score: float | None = Field(default=None, ge=0, le=1)


class LabelCreate(LabelFields):
    view_id: int


class LabelUpdate(BaseModel):
    """A partial update; ``revision`` is the revision the client last saw."""

    revision: int
    kind: LabelKind | None = None
    product_id: int | None = None
    instance: int | None = Field(default=None, ge=0)
    polygon: list[Any] | None = Field(default=None, description=POLYGON_DOC, examples=[POLYGON_EXAMPLE])
    status: LabelStatus | None = None
    visible_fraction: float | None = Field(default=None, ge=0, le=1)
    score: float | None = Field(default=None, ge=0, le=1)


class LabelSetItem(LabelFields):
    """One label of a bulk replace: with ``id`` it updates that label, without it creates one."""

    id: int | None = None


class LabelSetReplace(BaseModel):
    labels_revision: int
    labels: list[LabelSetItem]


class LabelOut(BaseModel):
    id: int
    view_id: int
    kind: LabelKind
    product_id: int | None
    instance: int
    polygon: list[list[list[float]]]
    source: LabelSource
    status: LabelStatus
    area: float
    bbox: list[float]
    angle_deg: float
    near_square: bool
    visible_fraction: float | None
    meets_criterion: bool
    score: float | None
    author: str | None
    revision: int
    created_at: datetime
    updated_at: datetime


class LabelWriteOut(LabelOut):
    """A label after a write, with the view's label-set revision that the write produced."""

    view_labels_revision: int


class LabelSetOut(BaseModel):
    view_id: int
    labels_revision: int
    data: list[LabelOut]
    count: int


class LabelHistoryEntry(BaseModel):
    revision: int
    action: HistoryAction
    author: str | None
    changed: list[str]
    data: dict[str, Any]
    at: datetime
