"""Textured products into the catalog through the product services: synth's 20 demo products, or a user's own
product from face photos and region rectangles (synth says which faces a shape needs and where the grasp is)."""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from labeling.vocabulary import ProductShape
from server.blobs import BlobStore
from server.db.models import Product
from server.images import ImageError, decode_colour
from server.schemas.products import ProductCreate
from server.schemas.products import Region as RegionIn
from server.services.errors import InvalidInput
from server.services.products import create_product, set_texture
from synth.products import DemoProduct, Region, demo_catalog, grasp_offset, required_faces


def _png(image: object) -> bytes:
    out = io.BytesIO()
    image.save(out, format="PNG")  # type: ignore[attr-defined]
    return out.getvalue()


def _region(region: Region) -> RegionIn:
    return RegionIn(face=region.face, u0=region.u0, v0=region.v0, u1=region.u1, v1=region.v1)


def install_demo_catalog(
    session: Session, blobs: BlobStore, products: list[DemoProduct] | None = None
) -> list[Product]:
    """Add the demo products that are not in the catalog yet (by slug); returns all 20, in catalog order."""
    out = []
    for demo in products or demo_catalog():
        existing = session.scalar(select(Product).where(Product.slug == demo.slug))
        if existing is None:
            existing = create_product(
                session,
                ProductCreate(
                    slug=demo.slug,
                    shape=ProductShape(demo.shape),
                    brand_text=demo.brand,
                    size_mm=demo.size_mm,
                    brand_region=_region(demo.brand_region),
                    barcode_region=_region(demo.barcode_region),
                    barcode=demo.barcode,
                    T_brand_grasp=grasp_offset(demo.shape, demo.size_mm),
                ),
            )
            for face, image in demo.faces.items():
                set_texture(session, blobs, existing.id, face, _png(image))
        out.append(existing)
    return out


def add_product_from_photos(
    session: Session,
    blobs: BlobStore,
    data: ProductCreate,
    photos: Mapping[str, Path],
) -> Product:
    """Create a product from face photos (box: six faces; cylinder: a wrap photo, caps optional); all or nothing."""
    missing = sorted(required_faces(data.shape) - set(photos))
    if missing:
        raise InvalidInput("faces", f"a {data.shape.value} needs photos of {', '.join(missing)}")
    images = {}
    for face, path in photos.items():
        try:
            images[face] = path.read_bytes()
            decode_colour(images[face], f"faces.{face}")
        except OSError as exc:
            raise InvalidInput(f"faces.{face}", f"cannot read {path}: {exc.strerror}") from None
        except ImageError as exc:
            raise InvalidInput(exc.field, exc.message) from None
    if data.T_brand_grasp is None:
        data = data.model_copy(update={"T_brand_grasp": grasp_offset(data.shape.value, data.size_mm)})
    product = create_product(session, data)  # photos are checked, so the textures below cannot fail on them
    for face, blob in images.items():
        set_texture(session, blobs, product.id, face, blob)
    return product
