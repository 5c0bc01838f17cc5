from __future__ import annotations

from fastapi import APIRouter

from labeling.vocabulary import Environment, Subset
from server.api.deps import AdminUser, CurrentUser, Limit, Offset, Reader, SessionDep, SessionRoute
from server.schemas.common import Page
from server.schemas.scenes import SceneCreate, SceneOut, SceneUpdate
from server.services import scenes as svc

router = APIRouter(prefix="/scenes", tags=["scenes"], route_class=SessionRoute)


@router.get("", response_model=Page[SceneOut])
def list_scenes(
    session: SessionDep,
    _: Reader,
    offset: Offset = 0,
    limit: Limit = 100,
    dataset_id: int | None = None,
    subset: Subset | None = None,
    environment: Environment | None = None,
) -> Page[SceneOut]:
    rows, count = svc.list_scenes(session, offset, limit, dataset_id, subset, environment)
    return Page(data=[SceneOut.model_validate(s) for s in rows], count=count)


@router.post("", response_model=SceneOut, status_code=201)
def create_scene(data: SceneCreate, session: SessionDep, _: CurrentUser) -> SceneOut:
    return SceneOut.model_validate(svc.create_scene(session, data))


@router.get("/{scene_id}", response_model=SceneOut)
def get_scene(scene_id: int, session: SessionDep, _: Reader) -> SceneOut:
    return SceneOut.model_validate(svc.get_scene(session, scene_id))


@router.patch("/{scene_id}", response_model=SceneOut)
def update_scene(scene_id: int, data: SceneUpdate, session: SessionDep, _: CurrentUser) -> SceneOut:
    return SceneOut.model_validate(svc.update_scene(session, scene_id, data))


@router.delete("/{scene_id}", status_code=204)
def delete_scene(scene_id: int, session: SessionDep, _: AdminUser) -> None:
    svc.delete_scene(session, scene_id)
