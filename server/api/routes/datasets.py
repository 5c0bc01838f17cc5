from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import AdminUser, Limit, Offset, Reader, SessionDep, SessionRoute
from server.schemas.benchmark import BenchmarkSubsetOut
from server.schemas.common import Page
from server.schemas.datasets import DatasetCreate, DatasetOut, DatasetStats, DatasetUpdate
from server.services import benchmark as benchmark_svc
from server.services import datasets as svc

router = APIRouter(prefix="/datasets", tags=["datasets"], route_class=SessionRoute)


@router.get("", response_model=Page[DatasetOut])
def list_datasets(session: SessionDep, _: Reader, offset: Offset = 0, limit: Limit = 100) -> Page[DatasetOut]:
    rows, count = svc.list_datasets(session, offset, limit)
    return Page(data=[DatasetOut.model_validate(d) for d in rows], count=count)


@router.post("", response_model=DatasetOut, status_code=201)
def create_dataset(data: DatasetCreate, session: SessionDep, _: AdminUser) -> DatasetOut:
    return DatasetOut.model_validate(svc.create_dataset(session, data))


@router.get("/{dataset_id}", response_model=DatasetOut)
def get_dataset(dataset_id: int, session: SessionDep, _: Reader) -> DatasetOut:
    return DatasetOut.model_validate(svc.get_dataset(session, dataset_id))


@router.get("/{dataset_id}/stats", response_model=DatasetStats)
def dataset_stats(dataset_id: int, session: SessionDep, _: Reader) -> DatasetStats:
    return svc.dataset_stats(session, dataset_id)


@router.get("/{dataset_id}/benchmark", response_model=list[BenchmarkSubsetOut])
def benchmark(dataset_id: int, session: SessionDep, _: Reader) -> list[BenchmarkSubsetOut]:
    """Per benchmark subset: scenes, objects and visible brand names beside the paper's, and a sample view."""
    return benchmark_svc.benchmark_out(session, dataset_id)


@router.patch("/{dataset_id}", response_model=DatasetOut)
def update_dataset(dataset_id: int, data: DatasetUpdate, session: SessionDep, _: AdminUser) -> DatasetOut:
    return DatasetOut.model_validate(svc.update_dataset(session, dataset_id, data))


@router.delete("/{dataset_id}", status_code=204)
def delete_dataset(dataset_id: int, session: SessionDep, _: AdminUser) -> None:
    svc.delete_dataset(session, dataset_id)
