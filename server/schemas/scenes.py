"""Scene schemas; poses are 4 × 4 ``T_world_obj`` in mm."""

from __future__ import annotations

from datetime import datetime

from pydantic import Field

from labeling.vocabulary import BrandFacing, Environment, Subset
from server.schemas.common import INT32_MAX, InputModel, OrmModel
from server.schemas.names import SafeName


class SceneObjectIn(InputModel):
    product_id: int
    instance: int = Field(ge=0, le=INT32_MAX)
    T_world_obj: list[list[float]] | None = None
    brand_facing: BrandFacing | None = None


class SceneObjectOut(OrmModel):
    product_id: int
    instance: int
    T_world_obj: list[list[float]] | None
    brand_facing: BrandFacing | None


class SceneCreate(InputModel):
    dataset_id: int
    name: SafeName
    environment: Environment
    subset: Subset | None = None
    seed: int | None = Field(default=None, ge=-INT32_MAX - 1, le=INT32_MAX)
    objects: list[SceneObjectIn] = Field(default_factory=list)


class SceneUpdate(InputModel):
    name: SafeName | None = None
    environment: Environment | None = None
    subset: Subset | None = None
    seed: int | None = Field(default=None, ge=-INT32_MAX - 1, le=INT32_MAX)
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
