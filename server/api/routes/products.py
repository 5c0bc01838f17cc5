from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Query, UploadFile

from server.api.deps import AdminUser, BlobsDep, Limit, Offset, Reader, SessionDep, SessionRoute
from server.schemas.common import Page
from server.schemas.products import ProductCreate, ProductOut, ProductUpdate
from server.services import products as svc

router = APIRouter(prefix="/products", tags=["products"], route_class=SessionRoute)


@router.get("", response_model=Page[ProductOut])
def list_products(
    session: SessionDep,
    _: Reader,
    offset: Offset = 0,
    limit: Limit = 100,
    q: Annotated[str | None, Query()] = None,
) -> Page[ProductOut]:
    rows, count = svc.list_products(session, offset, limit, q)
    return Page(data=[ProductOut.model_validate(p) for p in rows], count=count)


@router.post("", response_model=ProductOut, status_code=201)
def create_product(data: ProductCreate, session: SessionDep, _: AdminUser) -> ProductOut:
    return ProductOut.model_validate(svc.create_product(session, data))


@router.get("/{product_id}", response_model=ProductOut)
def get_product(product_id: int, session: SessionDep, _: Reader) -> ProductOut:
    return ProductOut.model_validate(svc.get_product(session, product_id))


@router.patch("/{product_id}", response_model=ProductOut)
def update_product(product_id: int, data: ProductUpdate, session: SessionDep, _: AdminUser) -> ProductOut:
    return ProductOut.model_validate(svc.update_product(session, product_id, data))


@router.put("/{product_id}/textures/{face}", response_model=ProductOut)
def set_texture(
    product_id: int,
    face: str,
    image: Annotated[UploadFile, File()],
    session: SessionDep,
    blobs: BlobsDep,
    _: AdminUser,
) -> ProductOut:
    return ProductOut.model_validate(svc.set_texture(session, blobs, product_id, face, image.file.read()))


@router.delete("/{product_id}", status_code=204)
def delete_product(product_id: int, session: SessionDep, _: AdminUser) -> None:
    svc.delete_product(session, product_id)
