"""Pre-labeller schemas: training and run requests, models, click-to-segment."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, Field

from server.db.enums import ModelKind
from server.schemas.common import INT32_MAX, InputModel, OrmModel, Seed


class TrainIn(InputModel):
    dataset_id: int
    kind: ModelKind = ModelKind.object
    epochs: int | None = Field(
        default=None, ge=1, le=10_000, description="Epochs; default: about `steps` optimiser steps."
    )
    steps: int | None = Field(
        default=None,
        ge=1,
        le=100_000,
        description="Optimiser steps (batches) when epochs is unset; default 2000 (object nets), 1500 (brand-name).",
    )
    holdout: float = Field(default=0.1, ge=0, lt=1, description="Fraction of labelled views held out to score.")
    max_views: int | None = Field(
        default=None, ge=1, le=INT32_MAX, description="Train on at most this many labelled views."
    )
    depth: bool = Field(default=True, description="Depth as an extra input channel (object nets).")
    seed: Seed = 0
    name: str | None = Field(default=None, max_length=128)


class RunIn(InputModel):
    dataset_id: int
    model_id: int
    limit: int | None = Field(default=None, ge=1, le=INT32_MAX, description="Pre-label at most this many views.")


class ModelOut(OrmModel):
    id: int
    name: str
    kind: ModelKind
    dataset_id: int | None
    config: dict[str, Any]
    trained_on: list[int] = Field(description="Ids of the labels that were the training targets.")
    metrics: dict[str, Any] = Field(description="heldout_iou, train_seconds, steps, train/held-out view ids, …")
    job_id: int | None
    created_at: datetime


class ClickIn(InputModel):
    x: float = Field(description="Click position, px from the left edge.")
    y: float = Field(description="Click position, px from the top edge.")


class ClickOut(BaseModel):
    polygon: list[list[list[float]]] = Field(description="Proposed outline: parts of [x, y] px points.")
    method: str = Field(description="rgbd (depth connected components) or grabcut (colour only).")
    area_px: float
