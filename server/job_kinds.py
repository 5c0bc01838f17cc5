"""The kinds of job a worker can run: each rebuilds its work from the job's stored parameters.

A job worker may run in another process or on another machine than the API that queued the job, so everything a
job needs is in its row (``params``, ``created_by_id``) or in the shared blob store and data folder. A kind is
*resumable* when running it again after its worker died continues or redoes it safely: a pre-label run skips the
views it already labelled, an export writes its zip atomically from scratch. Training is not: a dead worker's
training job is failed with the reason, to be started again by a person.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from pydantic import ValidationError

from labeling.formats.export import ExportCancelled
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Job
from server.jobs_runner import Report, Work
from server.schemas.exports import ExportIn
from server.schemas.prelabel import RunIn, TrainIn
from server.services import exports
from server.services.errors import Cancelled, InvalidInput
from server.settings import Settings

M = TypeVar("M", ExportIn, TrainIn, RunIn)


@dataclass(frozen=True)
class JobContext:
    """What a job's work may use: the database, the blob store, the settings (data folder) and its own row's
    id, parameters and owner."""

    db: Database
    blobs: BlobStore
    settings: Settings
    job_id: int
    params: dict[str, Any]
    user_id: int | None


@dataclass(frozen=True)
class JobKind:
    name: str
    build: Callable[[JobContext], Work]
    resumable: bool


def _parse(model: type[M], params: dict[str, Any]) -> M:
    try:
        return model.model_validate(params)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = ".".join(str(p) for p in first["loc"]) or "params"
        raise InvalidInput(f"params.{field}", first["msg"]) from None


def export_request(data: ExportIn) -> exports.ExportRequest:
    """The export service's request for an API export body."""
    return exports.ExportRequest(
        format=data.format,
        dataset_id=data.dataset_id,
        subsets=tuple(data.subsets),
        environment=data.environment,
        statuses=tuple(data.statuses),
        kinds=tuple(data.kinds),
        products=tuple(data.products),
        split=data.split,
        kfold=data.kfold,
        seed=data.seed,
        include_failing_brandnames=data.include_failing_brandnames,
    )


def _export(ctx: JobContext) -> Work:
    request = export_request(_parse(ExportIn, ctx.params))
    target = ctx.settings.data_dir / "exports" / f"export-{ctx.job_id}.zip"

    def work(report: Report) -> dict[str, Any]:
        def progress(done: int, total: int) -> bool:
            if done % 200 and done != total:
                return True
            return report(0.95 * done / total, f"views {done}/{total}")

        with ctx.db.read_session() as read:
            try:
                manifest = exports.run_export(read, ctx.blobs, request, target, progress)
            except ExportCancelled:
                raise Cancelled() from None
        return {"file": target.name, "manifest": manifest}

    return work


def _train(ctx: JobContext) -> Work:
    from server.services.prelabel_train import TrainRequest, train_model

    request = TrainRequest(**_parse(TrainIn, ctx.params).model_dump())
    request.check()
    return lambda report: train_model(ctx.db, ctx.blobs, request, ctx.user_id, report, ctx.job_id)


def _prelabel(ctx: JobContext) -> Work:
    from server.services.prelabel_run import prelabel_dataset

    data = _parse(RunIn, ctx.params)
    return lambda report: prelabel_dataset(
        ctx.db, ctx.blobs, data.dataset_id, data.model_id, ctx.user_id, report, data.limit
    )


KINDS: dict[str, JobKind] = {
    kind.name: kind
    for kind in (
        JobKind("export", _export, resumable=True),
        JobKind("prelabel-train", _train, resumable=False),
        JobKind("prelabel-run", _prelabel, resumable=True),
    )
}
RESUMABLE = frozenset(name for name, kind in KINDS.items() if kind.resumable)


def build_work(db: Database, blobs: BlobStore, settings: Settings, job: Job) -> Work:
    """The work of a claimed ``job``; :class:`InvalidInput` naming the parameter when its params do not parse."""
    kind = KINDS.get(job.kind)
    if kind is None:
        raise InvalidInput("kind", f"no job worker runs jobs of kind {job.kind!r}: known {sorted(KINDS)}")
    return kind.build(JobContext(db, blobs, settings, job.id, dict(job.params), job.created_by_id))
