"""Datasets and their summary counts."""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from server.db.enums import ReviewStatus
from server.db.models import Dataset, Label, Scene, View
from server.schemas.datasets import DatasetCreate, DatasetStats, DatasetUpdate
from server.services.errors import Conflict
from server.services.queries import get_or_404, paginate


def _name_free(session: Session, name: str, exclude_id: int | None = None) -> None:
    stmt = select(Dataset.id).where(Dataset.name == name)
    if exclude_id is not None:
        stmt = stmt.where(Dataset.id != exclude_id)
    if session.scalar(stmt) is not None:
        raise Conflict(f"a dataset named {name!r} already exists", field="name")


def create_dataset(session: Session, data: DatasetCreate, *, commit: bool = True) -> Dataset:
    """Create a dataset; ``commit=False`` lets an importer write it together with its scenes."""
    _name_free(session, data.name)
    dataset = Dataset(name=data.name, kind=data.kind, description=data.description)
    session.add(dataset)
    if commit:
        session.commit()
    else:
        session.flush()
    return dataset


def get_dataset(session: Session, dataset_id: int) -> Dataset:
    return get_or_404(session, Dataset, dataset_id, "dataset")


def dataset_by_name(session: Session, name: str) -> Dataset | None:
    return session.scalar(select(Dataset).where(Dataset.name == name))


def update_dataset(session: Session, dataset_id: int, data: DatasetUpdate) -> Dataset:
    dataset = get_dataset(session, dataset_id)
    if data.name is not None and data.name != dataset.name:
        _name_free(session, data.name, dataset_id)
        dataset.name = data.name
    if data.kind is not None:
        dataset.kind = data.kind
    if data.description is not None:
        dataset.description = data.description
    session.commit()
    return dataset


def delete_dataset(session: Session, dataset_id: int) -> None:
    """Delete a dataset with its scenes, views and labels (label history is kept)."""
    session.delete(get_dataset(session, dataset_id))
    session.commit()


def list_datasets(session: Session, offset: int, limit: int) -> tuple[list[Dataset], int]:
    return paginate(session, select(Dataset).order_by(Dataset.id), offset, limit)


def dataset_stats(session: Session, dataset_id: int) -> DatasetStats:
    get_dataset(session, dataset_id)
    scene_ids = select(Scene.id).where(Scene.dataset_id == dataset_id)
    scenes = session.scalar(select(func.count()).select_from(scene_ids.subquery())) or 0
    view_counts = dict(
        session.execute(
            select(View.review_status, func.count()).where(View.scene_id.in_(scene_ids)).group_by(View.review_status)
        ).all()
    )
    views = sum(view_counts.values())
    reviewed = views - view_counts.get(ReviewStatus.unreviewed, 0)
    label_rows = session.execute(
        select(Label.kind, func.count())
        .join(View, View.id == Label.view_id)
        .where(View.scene_id.in_(scene_ids))
        .group_by(Label.kind)
    ).all()
    return DatasetStats(
        dataset_id=dataset_id,
        scenes=scenes,
        views=views,
        labels={kind.value: count for kind, count in label_rows},
        reviewed_fraction=reviewed / views if views else 0.0,
    )
