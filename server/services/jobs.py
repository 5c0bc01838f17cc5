"""Jobs: long work with a status, a progress in [0, 1], a message and a result.

Workers report through :func:`report_progress`, which also tells them whether a cancel was requested. A job
found ``running`` or ``queued`` when the server starts was interrupted by a restart and is marked failed.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from server.db.enums import FINISHED_JOB_STATUSES, JobStatus, Role
from server.db.models import Job, User
from server.services.errors import Conflict, InvalidInput, PermissionDenied
from server.services.queries import get_or_404, paginate
from server.services.users import has_role

INTERRUPTED = "interrupted by a server restart"


def _now() -> datetime:
    return datetime.now(UTC)


def create_job(session: Session, kind: str, params: dict[str, Any], user: User | None) -> Job:
    job = Job(
        kind=kind,
        status=JobStatus.queued,
        params=params,
        created_by_id=user.id if user else None,
        created_at=_now(),
        updated_at=_now(),
    )
    session.add(job)
    session.commit()
    return job


def get_job(session: Session, job_id: int) -> Job:
    return get_or_404(session, Job, job_id, "job")


def list_jobs(
    session: Session, offset: int, limit: int, status: JobStatus | None = None, kind: str | None = None
) -> tuple[list[Job], int]:
    stmt = select(Job).order_by(Job.id.desc())
    if status is not None:
        stmt = stmt.where(Job.status == status)
    if kind is not None:
        stmt = stmt.where(Job.kind == kind)
    return paginate(session, stmt, offset, limit)


def report_progress(session: Session, job_id: int, progress: float, message: str = "") -> bool:
    """Record progress (0–1) of a running job; returns False when a cancel was requested."""
    if not 0.0 <= progress <= 1.0:
        raise InvalidInput("progress", f"must lie in [0, 1], got {progress}")
    job = get_job(session, job_id)
    if job.status is JobStatus.queued:
        job.status = JobStatus.running
    job.progress = progress
    job.message = message
    job.updated_at = _now()
    session.commit()
    return not job.cancel_requested


def finish_job(
    session: Session, job_id: int, status: JobStatus, message: str = "", result: dict[str, Any] | None = None
) -> Job:
    if status not in FINISHED_JOB_STATUSES:
        raise InvalidInput("status", f"a finished job is one of {sorted(s.value for s in FINISHED_JOB_STATUSES)}")
    job = get_job(session, job_id)
    job.status = status
    job.message = message
    job.result = result
    if status is JobStatus.succeeded:
        job.progress = 1.0
    job.updated_at = job.finished_at = _now()
    session.commit()
    return job


def request_cancel(session: Session, job_id: int, user: User) -> Job:
    """Ask a job to stop; only the one who started it or an admin may."""
    job = get_job(session, job_id)
    if job.created_by_id != user.id and not has_role(user, Role.admin):
        raise PermissionDenied(f"job {job_id} was started by someone else: only they or an admin can cancel it")
    if job.status in FINISHED_JOB_STATUSES:
        raise Conflict(f"job {job_id} has already finished ({job.status.value})")
    job.cancel_requested = True
    job.updated_at = _now()
    session.commit()
    return job


def fail_interrupted_jobs(session: Session) -> int:
    """Mark jobs left queued or running by a previous server process as failed; returns how many."""
    result = session.execute(
        update(Job)
        .where(Job.status.in_([JobStatus.queued, JobStatus.running]))
        .values(status=JobStatus.failed, message=INTERRUPTED, updated_at=_now(), finished_at=_now())
    )
    session.commit()
    return int(result.rowcount)  # type: ignore[attr-defined]
