"""Label schemas. Polygons are lists of parts, each a list of ``[x, y]`` pixel points (origin top-left).

Coordinates are typed loosely on purpose: the geometry validator checks them and names the exact point.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, Field

from labeling.vocabulary import LabelKind, LabelSource, LabelStatus
from server.db.enums import HistoryAction
from server.schemas.common import INT32_MAX, InputModel

INSTANCE_MAX = INT32_MAX  # the database's integer column, on SQLite and PostgreSQL alike
POLYGON_DOC = "Parts, each a list of [x, y] points in pixels (origin top-left); at least 3 points a part."
POLYGON_EXAMPLE = [[[100.0, 100.0], [300.0, 110.0], [298.0, 160.0], [98.0, 150.0]]]
READING_DOC = (
    "Brand names only: the direction in which the text reads, left to right along its baseline, in degrees in "
    "(-180, 180], counter-clockwise from the image's +x axis with the image's y axis pointing up (-180 is stored "
    "as 180). Left out, it is guessed from the polygon's long side and flagged `reading_guessed`."
)
Reading = Annotated[float | None, Field(default=None, ge=-180, le=180, allow_inf_nan=False, description=READING_DOC)]


class LabelFields(InputModel):
    kind: LabelKind
    product_id: int | None = None
    instance: int = Field(
        default=0, ge=0, le=INSTANCE_MAX, description="Groups labels of one object instance in the view."
    )
    polygon: list[Any] = Field(description=POLYGON_DOC, examples=[POLYGON_EXAMPLE])
    source: LabelSource = LabelSource.manual
    status: LabelStatus = LabelStatus.draft
    visible_fraction: float | None = Field(default=None, ge=0, le=1)
    score: float | None = Field(default=None, ge=0, le=1)
    reading_deg: Reading = None


class LabelCreate(LabelFields):
    view_id: int


class LabelUpdate(InputModel):
    """A partial update; ``revision`` is the revision the client last saw."""

    revision: int
    kind: LabelKind | None = None
    product_id: int | None = None
    instance: int | None = Field(default=None, ge=0, le=INSTANCE_MAX)
    polygon: list[Any] | None = Field(default=None, description=POLYGON_DOC, examples=[POLYGON_EXAMPLE])
    status: LabelStatus | None = None
    visible_fraction: float | None = Field(default=None, ge=0, le=1)
    score: float | None = Field(default=None, ge=0, le=1)
    reading_deg: Reading = None


class LabelSetItem(LabelFields):
    """One label of a bulk replace: with ``id`` it updates that label, without it creates one."""

    id: int | None = None


class LabelPatch(InputModel):
    """One label's changed fields in a save of changes; ``revision`` is the label's revision its author saw."""

    id: int
    revision: int
    kind: LabelKind | None = None
    product_id: int | None = None
    instance: int | None = Field(default=None, ge=0, le=INSTANCE_MAX)
    polygon: list[Any] | None = Field(default=None, description=POLYGON_DOC, examples=[POLYGON_EXAMPLE])
    source: LabelSource | None = None
    status: LabelStatus | None = None
    visible_fraction: float | None = Field(default=None, ge=0, le=1)
    score: float | None = Field(default=None, ge=0, le=1)
    reading_deg: Reading = None


class LabelDeletion(InputModel):
    id: int
    revision: int = Field(description="The label's revision its author saw.")


class LabelChanges(InputModel):
    """What changed in a view's labels since ``labels_revision``: the editor's autosave."""

    labels_revision: int
    create: list[LabelFields] = Field(default_factory=list)
    update: list[LabelPatch] = Field(default_factory=list)
    delete: list[LabelDeletion] = Field(default_factory=list)


class LabelSetReplace(InputModel):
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
    reading_deg: float | None = Field(description=READING_DOC)
    reading_guessed: bool = Field(description="The reading direction was guessed from the long side: confirm it.")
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


class LabelSetChanged(BaseModel):
    """The answer to a save of changes: the new label-set revision and only the labels it touched (``created``
    in the order they were sent)."""

    view_id: int
    labels_revision: int
    created: list[LabelOut]
    updated: list[LabelOut]
    deleted: list[int]


class LabelHistoryEntry(BaseModel):
    revision: int
    action: HistoryAction
    author: str | None
    changed: list[str]
    data: dict[str, Any]
    at: datetime
