from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from labeling.vocabulary import LabelKind, LabelSource, LabelStatus
from server.api.deps import CurrentUser, Limit, Offset, Reader, SessionDep, SessionRoute
from server.schemas.common import Page
from server.schemas.labels import LabelCreate, LabelHistoryEntry, LabelOut, LabelUpdate, LabelWriteOut
from server.services import labels as svc
from server.services.validation import polygons_checked_first

router = APIRouter(prefix="/labels", tags=["labels"], route_class=SessionRoute)


def _written(session: SessionDep, label_id: int, view_revision: int) -> LabelWriteOut:
    out = svc.labels_out(session, [svc.get_label(session, label_id)])[0]
    return LabelWriteOut(**out.model_dump(), view_labels_revision=view_revision)


@router.get("", response_model=Page[LabelOut])
def list_labels(
    session: SessionDep,
    _: Reader,
    offset: Offset = 0,
    limit: Limit = 100,
    view_id: int | None = None,
    kind: LabelKind | None = None,
    status: LabelStatus | None = None,
    source: LabelSource | None = None,
    product_id: int | None = None,
    reading_guessed: Annotated[
        bool | None, Query(description="true: brand names whose reading direction was guessed, to confirm")
    ] = None,
) -> Page[LabelOut]:
    rows, count = svc.list_labels(
        session,
        offset,
        limit,
        view_id=view_id,
        kind=kind,
        status=status,
        source=source,
        product_id=product_id,
        reading_guessed=reading_guessed,
    )
    return Page(data=svc.labels_out(session, rows), count=count)


@router.post("", response_model=LabelWriteOut, status_code=201)
def create_label(data: LabelCreate, session: SessionDep, user: CurrentUser) -> LabelWriteOut:
    with polygons_checked_first(session, [data.polygon]):
        label, view_revision = svc.create_label(session, data, user)
    return _written(session, label.id, view_revision)


@router.get("/{label_id}", response_model=LabelOut)
def get_label(label_id: int, session: SessionDep, _: Reader) -> LabelOut:
    return svc.labels_out(session, [svc.get_label(session, label_id)])[0]


@router.patch("/{label_id}", response_model=LabelWriteOut)
def update_label(label_id: int, data: LabelUpdate, session: SessionDep, user: CurrentUser) -> LabelWriteOut:
    """Update fields of a label seen at ``revision``; a stale revision is answered 409 with the current label."""
    with polygons_checked_first(session, [data.polygon]):
        label, view_revision = svc.update_label(session, label_id, data, user)
    return _written(session, label.id, view_revision)


@router.delete("/{label_id}", status_code=200)
def delete_label(label_id: int, session: SessionDep, user: CurrentUser, revision: int | None = None) -> dict[str, int]:
    return {"view_labels_revision": svc.delete_label(session, label_id, user, revision)}


@router.get("/{label_id}/history", response_model=list[LabelHistoryEntry])
def label_history(label_id: int, session: SessionDep, _: Reader) -> list[LabelHistoryEntry]:
    return svc.label_history(session, label_id)
