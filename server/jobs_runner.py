"""Run a job's work, in a background thread (API) or in the caller's (CLI), recording status, progress and result."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

from server.db.engine import Database
from server.db.enums import JobStatus
from server.services import jobs
from server.services.errors import Cancelled, ServiceError

log = logging.getLogger(__name__)

Report = Callable[[float, str], bool]
Work = Callable[[Report], dict[str, Any]]


def run_job(
    db: Database, job_id: int, work: Work, on_progress: Callable[[float, str], None] | None = None
) -> tuple[JobStatus, Any]:
    """Run ``work(report)`` now. ``report(progress, message)`` records progress in [0, 1] in its own short
    transaction and returns False once a cancel was requested (``work`` then raises Cancelled).
    ``work`` must not hold a write transaction while it reports. Returns the finished job's status and result;
    a KeyboardInterrupt cancels the job and is raised again."""

    def report(progress: float, message: str) -> bool:
        progress = min(max(progress, 0.0), 1.0)
        if on_progress is not None:
            on_progress(progress, message)
        with db.write_session() as session:
            return jobs.report_progress(session, job_id, progress, message)

    try:
        report(0.0, "started")
        result = work(report)
    except Cancelled as exc:
        _finish(db, job_id, JobStatus.cancelled, str(exc) or "cancelled", None)
        return JobStatus.cancelled, None
    except KeyboardInterrupt:
        _finish(db, job_id, JobStatus.cancelled, "interrupted", None)
        raise
    except ServiceError as exc:
        _finish(db, job_id, JobStatus.failed, exc.message, None)
        return JobStatus.failed, exc.message
    except Exception as exc:
        log.exception("job %d failed", job_id)
        _finish(db, job_id, JobStatus.failed, f"{exc.__class__.__name__}: {exc}", None)
        return JobStatus.failed, f"{exc.__class__.__name__}: {exc}"
    _finish(db, job_id, JobStatus.succeeded, "done", result)
    return JobStatus.succeeded, result


def start_job(db: Database, job_id: int, work: Work) -> threading.Thread:
    """Start :func:`run_job` in a daemon thread."""
    thread = threading.Thread(target=run_job, args=(db, job_id, work), name=f"job-{job_id}", daemon=True)
    thread.start()
    return thread


def _finish(db: Database, job_id: int, status: JobStatus, message: str, result: dict[str, Any] | None) -> None:
    with db.write_session() as session:
        jobs.finish_job(session, job_id, status, message, result)
