"""Export job schemas."""

from __future__ import annotations

from pydantic import BaseModel, Field

from labeling.vocabulary import Environment, LabelKind, LabelStatus, Subset


class ExportIn(BaseModel):
    format: str = Field(description="coco, labelme, masks, bop, yolo or cvat")
    dataset_id: int
    subsets: list[Subset] = []
    environment: Environment | None = None
    statuses: list[LabelStatus] = [LabelStatus.accepted]
    kinds: list[LabelKind] = []
    products: list[str] = Field(default=[], description="product slugs")
    split: str | None = Field(default=None, description="e.g. train=0.8,val=0.1,test=0.1 (grouped by scene)")
    kfold: int | None = Field(default=None, ge=2, description="k scene-grouped folds instead of --split")
    seed: int = 0
    include_failing_brandnames: bool = False


class CategoryOut(BaseModel):
    id: int
    name: str
    kind: str
    product: str | None
