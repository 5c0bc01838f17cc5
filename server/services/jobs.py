"""Jobs: long work with a status, a progress in [0, 1], a message and a result, queued in the database.

The API only enqueues (:func:`create_job`) and reads. A job worker claims the oldest queued job
(:func:`claim_job`: ``SELECT … FOR UPDATE SKIP LOCKED`` on PostgreSQL; on SQLite the write transaction's
``BEGIN IMMEDIATE`` lock serialises claims across processes), sends heartbeats while it runs it
(:func:`heartbeat`) and reports progress through :func:`report_progress`, which also tells it whether a cancel was
requested — from any process, since the flag is a column. A running job whose heartbeats stopped (its worker was
killed) is found by :func:`reap_stale_jobs` and failed with the reason, or queued again where its kind can resume.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import func, or_, select, update
from sqlalchemy.orm import Session

from server.db.enums import FINISHED_JOB_STATUSES, JobStatus, Role
from server.db.models import Job, User
from server.services.errors import Conflict, InvalidInput, PermissionDenied, TooManyRequests
from server.services.queries import get_or_404, paginate
from server.services.users import has_role

WAITING = "waiting for a job worker"


def _now() -> datetime:
    return datetime.now(UTC)


def create_job(
    session: Session,
    kind: str,
    params: dict[str, Any],
    user: User | None,
    worker: str | None = None,
    max_open: int | None = None,
) -> Job:
    """Queue a job for the job workers; with ``worker``, the caller runs it itself (the CLI): it is created
    running and claimed by ``worker``, so that no job worker takes it meanwhile. With ``max_open``, a user who
    already has that many queued or running jobs is refused (:class:`TooManyRequests`): one person cannot fill
    the queue for everyone."""
    if max_open is not None and user is not None:
        open_jobs = session.scalar(
            select(func.count(Job.id)).where(
                Job.created_by_id == user.id, Job.status.in_([JobStatus.queued, JobStatus.running])
            )
        )
        if (open_jobs or 0) >= max_open:
            raise TooManyRequests(
                f"you have {open_jobs} jobs queued or running (at most {max_open}): wait for one to finish", 30
            )
    now = _now()
    job = Job(
        kind=kind,
        status=JobStatus.queued if worker is None else JobStatus.running,
        message=WAITING if worker is None else f"run by {worker}",
        params=params,
        created_by_id=user.id if user else None,
        created_at=now,
        updated_at=now,
    )
    if worker is not None:
        job.worker, job.heartbeat_at, job.started_at, job.attempts = worker, now, now, 1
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


def report_progress(
    session: Session, job_id: int, progress: float, message: str = "", worker: str | None = None
) -> bool:
    """Record progress (0–1) of a running job; returns False when a cancel was requested, or when ``worker``
    (if given) no longer owns the job: it was taken for dead and given to another, so this one must stop."""
    if not 0.0 <= progress <= 1.0:
        raise InvalidInput("progress", f"must lie in [0, 1], got {progress}")
    job = get_job(session, job_id)
    if worker is not None and (job.worker != worker or job.status is not JobStatus.running):
        session.rollback()
        return False
    if job.status is JobStatus.queued:
        job.status = JobStatus.running
    job.progress = progress
    job.message = message
    job.updated_at = _now()
    session.commit()
    return not job.cancel_requested


def finish_job(
    session: Session,
    job_id: int,
    status: JobStatus,
    message: str = "",
    result: dict[str, Any] | None = None,
    worker: str | None = None,
) -> Job:
    """Record a job's end. With ``worker``, only while that worker still owns the running job (a worker taken
    for dead must not overwrite what its successor does): otherwise :class:`Conflict`."""
    if status not in FINISHED_JOB_STATUSES:
        raise InvalidInput("status", f"a finished job is one of {sorted(s.value for s in FINISHED_JOB_STATUSES)}")
    job = get_job(session, job_id)
    if worker is not None and (job.worker != worker or job.status is not JobStatus.running):
        session.rollback()
        raise Conflict(f"job {job_id} is no longer run by {worker} ({job.status.value}, {job.worker})")
    job.status = status
    job.message = message
    job.result = result
    if status is JobStatus.succeeded:
        job.progress = 1.0
    job.updated_at = job.finished_at = _now()
    session.commit()
    return job


def request_cancel(session: Session, job_id: int, user: User) -> Job:
    """Ask a job to stop; only the one who started it or an admin may. A queued job is cancelled at once; a
    running one stops at its next progress report, in whichever process runs it."""
    job = get_job(session, job_id)
    if job.created_by_id != user.id and not has_role(user, Role.admin):
        raise PermissionDenied(f"job {job_id} was started by someone else: only they or an admin can cancel it")
    if job.status in FINISHED_JOB_STATUSES:
        raise Conflict(f"job {job_id} has already finished ({job.status.value})")
    job.cancel_requested = True
    job.updated_at = _now()
    if job.status is JobStatus.queued:
        job.status = JobStatus.cancelled
        job.message = "cancelled before a worker took it"
        job.finished_at = job.updated_at
    session.commit()
    return job


def claim_job(session: Session, worker: str, kinds: Collection[str] | None = None) -> Job | None:
    """Take the oldest queued job (of ``kinds``, if given) for ``worker``: it becomes running, claimed and
    heartbeating now, in one committed transaction. Two workers never take the same job: PostgreSQL skips rows
    another transaction has locked; SQLite's write sessions begin IMMEDIATE, so claims queue one after another,
    and the guarded UPDATE (``status = 'queued'``) refuses a job taken in between anyway."""
    stmt = select(Job.id).where(Job.status == JobStatus.queued).order_by(Job.id).limit(1)
    if kinds is not None:
        stmt = stmt.where(Job.kind.in_(list(kinds)))
    if session.get_bind().dialect.name == "postgresql":
        stmt = stmt.with_for_update(skip_locked=True)
    job_id = session.scalar(stmt)
    if job_id is None:
        session.commit()
        return None
    now = _now()
    taken = session.execute(
        update(Job)
        .where(Job.id == job_id, Job.status == JobStatus.queued)
        .values(
            status=JobStatus.running,
            worker=worker,
            heartbeat_at=now,
            updated_at=now,
            started_at=now,
            attempts=Job.attempts + 1,
            message=f"claimed by {worker}",
        )
        .execution_options(synchronize_session=False)
    )
    session.commit()
    if not taken.rowcount:  # type: ignore[attr-defined]
        return None
    return session.get(Job, job_id, populate_existing=True)


def start_job_here(session: Session, job_id: int, worker: str) -> Job:
    """Mark a job this process created and runs itself (the CLI) as running and claimed by ``worker``."""
    job = get_job(session, job_id)
    if job.status is not JobStatus.queued:
        raise Conflict(f"job {job_id} is {job.status.value}, not queued")
    now = _now()
    job.status, job.worker, job.heartbeat_at, job.started_at = JobStatus.running, worker, now, now
    job.attempts += 1
    job.updated_at = now
    session.commit()
    return job


def heartbeat(session: Session, job_ids: Collection[int], worker: str) -> set[int]:
    """Record that ``worker`` still runs ``job_ids``; returns those of them it no longer owns (finished, cancelled
    while queued, or given to another worker after this one was taken for dead)."""
    if not job_ids:
        return set()
    now = _now()
    session.execute(
        update(Job)
        .where(Job.id.in_(list(job_ids)), Job.worker == worker, Job.status == JobStatus.running)
        .values(heartbeat_at=now)
        .execution_options(synchronize_session=False)
    )
    owned = set(
        session.scalars(
            select(Job.id).where(Job.id.in_(list(job_ids)), Job.worker == worker, Job.status == JobStatus.running)
        )
    )
    session.commit()
    return set(job_ids) - owned


def requeue(session: Session, job_id: int, worker: str, why: str) -> bool:
    """Put a running job of ``worker`` back in the queue (its kind resumes where it stopped); False if the
    worker no longer owns it."""
    done = session.execute(
        update(Job)
        .where(Job.id == job_id, Job.worker == worker, Job.status == JobStatus.running)
        .values(status=JobStatus.queued, worker=None, heartbeat_at=None, message=why, updated_at=_now())
        .execution_options(synchronize_session=False)
    )
    session.commit()
    return bool(done.rowcount)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class Reaped:
    """A running job whose worker stopped sending heartbeats, and what became of it."""

    job_id: int
    kind: str
    worker: str | None
    resumed: bool


def reap_stale_jobs(
    session: Session, stale_after: timedelta, resumable: Collection[str], max_attempts: int = 3
) -> list[Reaped]:
    """Fail, or queue again, every running job whose worker sent no heartbeat for ``stale_after``.

    A job of a ``resumable`` kind that was claimed fewer than ``max_attempts`` times goes back to the queue (the
    next worker continues where the dead one stopped); any other is failed with a message naming the worker and its
    last heartbeat. A running job without a heartbeat at all (left by a process of an older version) counts as
    stale."""
    now = _now()
    cutoff = now - stale_after
    stale = session.scalars(
        select(Job)
        .where(Job.status == JobStatus.running, or_(Job.heartbeat_at.is_(None), Job.heartbeat_at < cutoff))
        .order_by(Job.id)
    ).all()
    reaped = []
    for job in stale:
        last = job.heartbeat_at.strftime("%H:%M:%S UTC") if job.heartbeat_at else "never"
        who = job.worker or "its process"
        if job.cancel_requested:
            values: dict[str, Any] = {
                "status": JobStatus.cancelled,
                "message": f"{who} stopped sending heartbeats (last {last}) after a cancel was requested",
                "finished_at": now,
            }
        elif job.kind in resumable and job.attempts < max_attempts:
            values = {
                "status": JobStatus.queued,
                "worker": None,
                "heartbeat_at": None,
                "message": f"{who} stopped sending heartbeats (last {last}); queued again to resume",
            }
        else:
            why = "cannot resume: start it again" if job.kind not in resumable else f"{job.attempts} attempts"
            values = {
                "status": JobStatus.failed,
                "message": f"{who} stopped sending heartbeats (last {last}); {why}",
                "finished_at": now,
            }
        done = session.execute(
            update(Job)
            .where(Job.id == job.id, Job.status == JobStatus.running, Job.worker.is_not_distinct_from(job.worker))
            .where(or_(Job.heartbeat_at.is_(None), Job.heartbeat_at < cutoff))
            .values(updated_at=now, **values)
            .execution_options(synchronize_session=False)
        )
        if done.rowcount:  # type: ignore[attr-defined]
            reaped.append(Reaped(job.id, job.kind, job.worker, values["status"] is JobStatus.queued))
    session.commit()
    return reaped
