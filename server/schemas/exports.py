"""Export job schemas."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, Field

from labeling.vocabulary import Environment, LabelKind, LabelStatus, Subset
from server.schemas.common import Seed


class ExportIn(BaseModel):
    format: str = Field(max_length=16, description="coco, labelme, masks, bop, yolo or cvat")
    dataset_id: int
    subsets: list[Subset] = []
    environment: Environment | None = None
    statuses: list[LabelStatus] = [LabelStatus.accepted]
    kinds: list[LabelKind] = []
    products: list[Annotated[str, Field(max_length=64)]] = Field(default=[], description="product slugs")
    split: str | None = Field(
        default=None, max_length=200, description="e.g. train=0.8,val=0.1,test=0.1 (grouped by scene)"
    )
    kfold: int | None = Field(default=None, ge=2, le=1000, description="k scene-grouped folds instead of --split")
    seed: Seed = 0
    include_failing_brandnames: bool = False


class CategoryOut(BaseModel):
    id: int
    name: str
    kind: str
    product: str | None
