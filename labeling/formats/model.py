"""The one model every exporter reads: views with their labels, poses and categories (frozen dataclasses).

Pixel coordinates, origin top-left; poses are 4 × 4 row-major ``T_a_b`` in mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from labeling.geometry import Parts

KINDS = ("object", "brandname", "barcode")


@dataclass(frozen=True)
class Category:
    """An export category: a kind, optionally narrowed to one product. Ids start at 1 (COCO)."""

    id: int
    kind: str
    product: str | None

    @property
    def name(self) -> str:
        return f"{self.kind}/{self.product}" if self.product else self.kind


def categories_for(products: list[str]) -> list[Category]:
    """Stable categories: for each kind, the kind alone, then kind × product in catalog order.

    Ids depend only on the catalog's product order (new products append), not on what an export holds.
    """
    out: list[Category] = []
    for kind in KINDS:
        for product in [None, *products]:
            out.append(Category(len(out) + 1, kind, product))
    return out


@dataclass(frozen=True)
class ExportLabel:
    id: int
    kind: str
    product: str | None
    instance: int
    parts: Parts
    status: str = "accepted"
    source: str = "manual"
    score: float | None = None
    visible_fraction: float | None = None
    angle_deg: float = 0.0


@dataclass(frozen=True)
class ExportObject:
    product: str
    instance: int
    T_world_obj: list[list[float]] | None
    brand_facing: str | None = None


@dataclass(frozen=True)
class ExportView:
    id: int
    scene_id: int
    scene: str
    index: int
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    colour_ext: str = "png"
    has_depth: bool = False
    subset: str | None = None
    T_world_cam: list[list[float]] | None = None
    labels: tuple[ExportLabel, ...] = ()
    objects: tuple[ExportObject, ...] = field(default=())

    @property
    def stem(self) -> str:
        """Path stem of this view's files inside an export: ``<scene>/<index>``."""
        return f"{self.scene}/{self.index:04d}"

    @property
    def image_path(self) -> str:
        return f"images/{self.stem}.{self.colour_ext}"

    @property
    def depth_path(self) -> str:
        return f"depth/{self.stem}.png"
