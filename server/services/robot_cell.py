"""The catalog as the robot cell needs it: products with their textures and grasp offsets, and a stored scene's
objects at their stored poses (a benchmark scene loads into the simulated cell unchanged).

Units: millimetres; ``T_world_obj`` in the scene's (tote) frame, which is the cell's world frame.
"""

from __future__ import annotations

import numpy as np
from PIL import Image
from sqlalchemy import select
from sqlalchemy.orm import Session

from robot.cell_scene import CellObject, CellProduct
from server.blobs import BlobStore
from server.db.models import Product, Scene
from server.services.datasets import dataset_by_name
from server.services.errors import InvalidInput, NotFound


def _faces(blobs: BlobStore, product: Product) -> dict[str, Image.Image]:
    faces = {}
    for face, digest in product.textures.items():
        with Image.open(blobs.path(digest)) as image:
            faces[face] = image.convert("RGB")
    return faces


def cell_product(blobs: BlobStore, product: Product) -> CellProduct:
    """One catalog product with its face textures read from the blob store."""
    if not product.textures:
        raise InvalidInput("products", f"{product.slug} has no textures: the cell's camera cannot render it")
    return CellProduct(
        product.slug,
        product.shape.value,
        dict(product.size_mm),
        product.brand_region,
        product.barcode_region,
        _faces(blobs, product),
        product.T_brand_grasp,
    )


def cell_catalog(session: Session, blobs: BlobStore) -> dict[str, CellProduct]:
    """Every textured product, by slug."""
    rows = session.scalars(select(Product).order_by(Product.id)).all()
    catalog = {p.slug: cell_product(blobs, p) for p in rows if p.textures}
    if not catalog:
        raise InvalidInput("products", "the catalog has no textured products: run `textpnp synth products demo` first")
    return catalog


def scene_cell_objects(session: Session, blobs: BlobStore, dataset: str, scene: str) -> list[CellObject]:
    """The objects of scene ``scene`` of dataset ``dataset`` at their stored poses; fails naming what is missing
    (the dataset, the scene, an object's pose or textures)."""
    found = dataset_by_name(session, dataset)
    if found is None:
        raise NotFound("dataset", dataset)
    row = session.scalar(select(Scene).where(Scene.dataset_id == found.id, Scene.name == scene))
    if row is None:
        # name a few of the dataset's scenes: no other command lists them
        names = session.scalars(select(Scene.name).where(Scene.dataset_id == found.id).order_by(Scene.name)).all()
        known = ", ".join(names[:6]) + (f" … ({len(names)} in all)" if len(names) > 6 else "") if names else "none"
        raise InvalidInput("scene", f"{dataset}/{scene} does not exist (its scenes: {known})")
    if not row.objects:
        raise InvalidInput("scene", f"{dataset}/{scene} has no objects")
    products: dict[int, CellProduct] = {}
    out = []
    for o in row.objects:
        if o.T_world_obj is None:
            raise InvalidInput("scene", f"{dataset}/{scene}: object {o.instance} has no stored pose")
        if o.product_id not in products:
            product = session.get(Product, o.product_id)
            assert product is not None  # a foreign key
            products[o.product_id] = cell_product(blobs, product)
        out.append(CellObject(o.instance, products[o.product_id], np.asarray(o.T_world_obj, np.float64)))
    return out
