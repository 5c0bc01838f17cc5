"""The one model every exporter reads: views with their labels, poses and categories (frozen dataclasses).

Pixel coordinates, origin top-left; poses are 4 × 4 row-major ``T_a_b`` in mm.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from labeling.geometry import Parts

KINDS = ("object", "brandname", "barcode")


CATEGORY_KIND_STRIDE = 10_000
"""Category ids (COCO, from 1) follow one fixed scheme, so they stay put when products are added or deleted:

- the bare kinds: ``object`` = 1, ``brandname`` = 2, ``barcode`` = 3;
- kind × product: (the kind's position in ``KINDS`` + 1) × 10,000 + the product's database id, e.g. product 7 gives
  ``object/…`` = 10007, ``brandname/…`` = 20007, ``barcode/…`` = 30007.

Product ids run from 1 to 9,999. YOLO needs contiguous classes: its class is a category's position in the list
:func:`categories_for` returns, not its id."""


@dataclass(frozen=True)
class Category:
    """An export category: a kind, optionally narrowed to one product (``product`` its slug, ``product_id`` its
    database id where known). Ids start at 1 (COCO); see :data:`CATEGORY_KIND_STRIDE`."""

    id: int
    kind: str
    product: str | None
    product_id: int | None = None

    @property
    def name(self) -> str:
        return f"{self.kind}/{self.product}" if self.product else self.kind


def category_id(kind: str, product_id: int | None) -> int:
    """The fixed category id of ``kind`` (one of ``KINDS``) alone or narrowed to product ``product_id``."""
    if kind not in KINDS:
        raise ValueError(f"kind: must be one of {', '.join(KINDS)}, got {kind!r}")
    position = KINDS.index(kind)
    if product_id is None:
        return position + 1
    if isinstance(product_id, bool) or not isinstance(product_id, int) or not 1 <= product_id < CATEGORY_KIND_STRIDE:
        raise ValueError(f"product_id: must be an integer in [1, {CATEGORY_KIND_STRIDE - 1}], got {product_id!r}")
    return (position + 1) * CATEGORY_KIND_STRIDE + product_id


def categories_for(products: Sequence[tuple[int, str]]) -> list[Category]:
    """The categories of a catalog given as (product id, slug) pairs in catalog order: for each kind, the kind
    alone, then kind × product. Ids come from :func:`category_id`, so they depend on each product's id alone,
    never on the order or number of products, nor on what an export holds."""
    out: list[Category] = []
    for kind in KINDS:
        out.append(Category(category_id(kind, None), kind, None))
        for product_id, slug in products:
            out.append(Category(category_id(kind, product_id), kind, slug, product_id))
    return out


def held_categories(categories: Sequence[Category], views: Iterable[ExportView]) -> list[Category]:
    """The categories (in ``categories``' order) that at least one label of ``views`` falls in: what an export
    lists (COCO categories, CVAT labels, YOLO names), so that no class is a placeholder. Ids stay the catalog's."""
    used = {(label.kind, label.product) for view in views for label in view.labels}
    return [c for c in categories if (c.kind, c.product) in used]


def view_stem(scene: str, index: int) -> str:
    """The one path template of a view's files (exports, prediction maps): ``<scene>/<index:04d>``."""
    return f"{scene}/{index:04d}"


def prediction_map_path(scene: str, index: int) -> str:
    """Where a view's brand-name class map lies inside a prediction folder: ``<scene>/<index:04d>.png``.

    ``textpnp prelabel predict`` writes it and ``textpnp eval`` reads it, both through this function; a masks
    export's ``masks/brandname/`` folder has the same layout.
    """
    return f"{view_stem(scene, index)}.png"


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
    reading_deg: float | None = None  # brand names: degrees in (-180, 180], counter-clockwise from +x, y up
    reading_guessed: bool = False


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
        """Path stem of this view's files inside an export: :func:`view_stem`."""
        return view_stem(self.scene, self.index)

    @property
    def image_name(self) -> str:
        """The colour image's path relative to the export's ``images/`` folder (COCO ``file_name``, CVAT name)."""
        return f"{self.stem}.{self.colour_ext}"

    @property
    def image_path(self) -> str:
        return f"images/{self.image_name}"

    @property
    def depth_path(self) -> str:
        return f"depth/{self.stem}.png"
