from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from server.api.deps import CurrentUser, Limit, Offset, Reader, SessionDep, SessionRoute
from server.db.enums import JobStatus
from server.db.models import User
from server.schemas.common import Page
from server.schemas.jobs import JobOut
from server.services import jobs as svc

router = APIRouter(prefix="/jobs", tags=["jobs"], route_class=SessionRoute)


def enqueue(request: Request, session: SessionDep, kind: str, params: dict[str, Any], user: User) -> JobOut:
    """Queue a job for the job workers (and wake this process's own, when it runs jobs); 429 past the user's
    ``max_open_jobs``."""
    job = svc.create_job(session, kind, params, user, max_open=request.app.state.settings.max_open_jobs)
    worker = getattr(request.app.state, "jobs", None)  # absent when the app runs without its lifespan
    if worker is not None:
        worker.wake()
    return JobOut.model_validate(job)


@router.get("", response_model=Page[JobOut])
def list_jobs(
    session: SessionDep,
    _: Reader,
    offset: Offset = 0,
    limit: Limit = 100,
    status: JobStatus | None = None,
    kind: str | None = None,
) -> Page[JobOut]:
    rows, count = svc.list_jobs(session, offset, limit, status, kind)
    return Page(data=[JobOut.model_validate(j) for j in rows], count=count)


@router.get("/{job_id}", response_model=JobOut)
def get_job(job_id: int, session: SessionDep, _: Reader) -> JobOut:
    return JobOut.model_validate(svc.get_job(session, job_id))


@router.post("/{job_id}/cancel", response_model=JobOut)
def cancel_job(job_id: int, session: SessionDep, user: CurrentUser) -> JobOut:
    return JobOut.model_validate(svc.request_cancel(session, job_id, user))
