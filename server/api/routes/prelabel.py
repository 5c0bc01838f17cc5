"""Pre-labeller routes: train and run as jobs, the model registry, click-to-segment."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, File, Form, Request, Response, UploadFile

from server.api.deps import BlobsDep, CurrentUser, Limit, Offset, Reader, SessionDep, SessionRoute
from server.api.routes.jobs import enqueue
from server.db.enums import ModelKind, Role
from server.schemas.common import Page
from server.schemas.jobs import JobOut
from server.schemas.prelabel import ClickIn, ClickOut, ModelOut, RunIn, TrainIn
from server.services import prelabel_models as models
from server.services.click import click_segment
from server.services.datasets import get_dataset
from server.services.users import require_role

router = APIRouter(tags=["prelabel"], route_class=SessionRoute)


@router.post("/prelabel/train", response_model=JobOut, status_code=202)
def train(data: TrainIn, request: Request, session: SessionDep, user: CurrentUser) -> JobOut:
    """Queue training a pre-labeller (reviewer role); the job's result names the new model and its held-out IoU."""
    from server.services.prelabel_train import TrainRequest

    require_role(user, Role.reviewer, "training a pre-labeller")
    get_dataset(session, data.dataset_id)
    TrainRequest(**data.model_dump()).check()
    return enqueue(request, session, "prelabel-train", data.model_dump(mode="json"), user)


@router.post("/prelabel/run", response_model=JobOut, status_code=202)
def run(data: RunIn, request: Request, session: SessionDep, user: CurrentUser) -> JobOut:
    """Queue pre-labelling the dataset's views that have no labels of the model's kind (reviewer role)."""
    require_role(user, Role.reviewer, "running the pre-labeller")
    get_dataset(session, data.dataset_id)
    models.get_model(session, data.model_id)
    return enqueue(request, session, "prelabel-run", data.model_dump(mode="json"), user)


@router.get("/models", response_model=Page[ModelOut])
def list_models(
    session: SessionDep,
    _: Reader,
    offset: Offset = 0,
    limit: Limit = 100,
    kind: ModelKind | None = None,
    dataset_id: int | None = None,
) -> Page[ModelOut]:
    rows, count = models.list_models(session, offset, limit, kind, dataset_id)
    return Page(data=[ModelOut.model_validate(m) for m in rows], count=count)


@router.get("/models/{model_id}", response_model=ModelOut)
def get_model(model_id: int, session: SessionDep, _: Reader) -> ModelOut:
    return ModelOut.model_validate(models.get_model(session, model_id))


@router.get("/models/{model_id}/checkpoint", responses={200: {"content": {"application/octet-stream": {}}}})
def download_checkpoint(model_id: int, session: SessionDep, blobs: BlobsDep, _: Reader) -> Response:
    model = models.get_model(session, model_id)
    return Response(
        blobs.get(model.checkpoint_blob),
        media_type="application/octet-stream",
        headers={"Content-Disposition": f'attachment; filename="textpnp-model-{model_id}.pt"'},
    )


@router.post("/models", response_model=ModelOut, status_code=201)
def import_model(
    session: SessionDep,
    blobs: BlobsDep,
    user: CurrentUser,
    checkpoint: Annotated[UploadFile, File(description="A textpnp-prelabel checkpoint (.pt).")],
    name: Annotated[str, Form(max_length=128)],
    dataset_id: Annotated[int | None, Form()] = None,
) -> ModelOut:
    """Register your own checkpoint; a corrupt or mismatched one is refused with 422 naming the problem."""
    require_role(user, Role.reviewer, "importing a model")
    model = models.import_model(session, blobs, checkpoint.file.read(), name, user, dataset_id)
    return ModelOut.model_validate(model)


@router.post("/views/{view_id}/click-segment", response_model=ClickOut)
def click(view_id: int, data: ClickIn, session: SessionDep, blobs: BlobsDep, _: CurrentUser) -> ClickOut:
    """Propose the outline of the object under a click (RGB-D components, GrabCut without depth)."""
    return click_segment(session, blobs, view_id, data)
