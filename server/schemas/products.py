"""Product schemas. Sizes in mm; regions are rectangles in a face's texture coordinates [0, 1]."""

from __future__ import annotations

from datetime import datetime

from pydantic import Field, model_validator

from labeling.vocabulary import ProductShape
from server.schemas.common import InputModel, OrmModel

SLUG_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,63}$"
BOX_FACES = ("front", "back", "left", "right", "top", "bottom")
CYLINDER_FACES = ("wrap", "top", "bottom")
SIZE_KEYS = {ProductShape.box: ("width", "depth", "height"), ProductShape.cylinder: ("radius", "height")}
FACES = {ProductShape.box: BOX_FACES, ProductShape.cylinder: CYLINDER_FACES}


class Region(InputModel):
    """A rectangle on one face: ``u0 < u1``, ``v0 < v1`` in [0, 1], v down the texture image."""

    face: str = Field(max_length=16)
    u0: float = Field(ge=0, le=1)
    v0: float = Field(ge=0, le=1)
    u1: float = Field(ge=0, le=1)
    v1: float = Field(ge=0, le=1)

    @model_validator(mode="after")
    def _ordered(self) -> Region:
        if not (self.u0 < self.u1 and self.v0 < self.v1):
            raise ValueError("needs u0 < u1 and v0 < v1")
        return self


class ProductBase(InputModel):
    brand_text: str = Field(min_length=1, max_length=128)
    size_mm: dict[str, float]
    brand_region: Region | None = None
    barcode_region: Region | None = None
    barcode: str | None = Field(default=None, pattern=r"^[0-9]{8,14}$")
    T_brand_grasp: list[list[float]] | None = None


class ProductCreate(ProductBase):
    slug: str = Field(pattern=SLUG_PATTERN)
    shape: ProductShape


class ProductUpdate(InputModel):
    brand_text: str | None = Field(default=None, min_length=1, max_length=128)
    size_mm: dict[str, float] | None = None
    brand_region: Region | None = None
    barcode_region: Region | None = None
    barcode: str | None = Field(default=None, pattern=r"^[0-9]{8,14}$")
    T_brand_grasp: list[list[float]] | None = None


class ProductOut(OrmModel):
    id: int
    slug: str
    brand_text: str
    shape: ProductShape
    size_mm: dict[str, float]
    textures: dict[str, str]
    brand_region: Region | None
    barcode_region: Region | None
    barcode: str | None
    T_brand_grasp: list[list[float]] | None
    created_at: datetime
