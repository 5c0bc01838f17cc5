"""Scene schemas; poses are 4 × 4 ``T_world_obj`` in mm."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from labeling.vocabulary import BrandFacing, Environment, Subset
from server.schemas.common import OrmModel


class SceneObjectIn(BaseModel):
    product_id: int
    instance: int = Field(ge=0)
    T_world_obj: list[list[float]] | None = None
    brand_facing: BrandFacing | None = None


class SceneObjectOut(OrmModel):
    product_id: int
    instance: int
    T_world_obj: list[list[float]] | None
    brand_facing: BrandFacing | None


class SceneCreate(BaseModel):
    dataset_id: int
    name: str = Field(min_length=1, max_length=128)
    environment: Environment
    subset: Subset | None = None
    seed: int | None = None
    objects: list[SceneObjectIn] = []


class SceneUpdate(BaseModel):
    name: str | None = Field(default=None, min_length=1, max_length=128)
    environment: Environment | None = None
    subset: Subset | None = None
    seed: int | None = None
    objects: list[SceneObjectIn] | None = None


class SceneOut(OrmModel):
    id: int
    dataset_id: int
    name: str
    environment: Environment
    subset: Subset | None
    seed: int | None
    objects: list[SceneObjectOut]
    created_at: datetime
