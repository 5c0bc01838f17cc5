"""View schemas: pinhole intrinsics in px, ``T_world_cam`` in mm."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from labeling.vocabulary import ViewStatus
from server.db.enums import ReviewStatus
from server.schemas.common import INT32_MAX, InputModel


class Intrinsics(InputModel):
    """Pinhole intrinsics in px; ``width``/``height`` must match the image when given."""

    fx: float = Field(gt=0, allow_inf_nan=False)
    fy: float = Field(gt=0, allow_inf_nan=False)
    cx: float = Field(allow_inf_nan=False)
    cy: float = Field(allow_inf_nan=False)
    width: int | None = Field(default=None, gt=0, le=INT32_MAX)
    height: int | None = Field(default=None, gt=0, le=INT32_MAX)


class ViewMeta(InputModel):
    """The non-image fields of a view upload (sent as form fields beside the files)."""

    scene_id: int
    index: int = Field(ge=0, le=INT32_MAX)
    intrinsics: Intrinsics
    T_world_cam: list[list[float]] | None = None
    status: ViewStatus = ViewStatus.ok
    augmentation: str | None = Field(default=None, max_length=32)
    parent_view_id: int | None = None
    missing_reason: str | None = Field(
        default=None, max_length=500, description="Why a view with status 'missing' has no images (capture)."
    )


class ViewUpdate(InputModel):
    index: int | None = Field(default=None, ge=0, le=INT32_MAX)
    intrinsics: Intrinsics | None = None
    T_world_cam: list[list[float]] | None = None
    augmentation: str | None = Field(default=None, max_length=32)


class ReviewIn(InputModel):
    status: ReviewStatus
    comment: str = Field(default="", max_length=4000)
    labels_revision: int = Field(description="The view's label-set revision the reviewer looked at.")


class ViewOut(BaseModel):
    id: int
    scene_id: int
    dataset_id: int
    index: int
    status: ViewStatus
    width: int
    height: int
    intrinsics: Intrinsics
    T_world_cam: list[list[float]] | None
    has_colour: bool
    has_depth: bool
    augmentation: str | None
    parent_view_id: int | None
    missing_reason: str | None = None
    labels_revision: int
    review_status: ReviewStatus
    review_comment: str
    reviewed_by: str | None
    label_counts: dict[str, int]
    drafts: int = 0
    created_at: datetime
