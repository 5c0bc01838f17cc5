"""Run a job's work in a background thread, recording its status, progress and result."""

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


class JobCancelled(Exception):
    pass


def start_job(db: Database, job_id: int, work: Work) -> threading.Thread:
    """Start ``work(report)`` in a thread. ``report(progress, message)`` records progress in [0, 1] in its own
    short transaction and returns False once a cancel was requested (``work`` then raises JobCancelled).
    ``work`` must not hold a write transaction while it reports."""

    def report(progress: float, message: str) -> bool:
        with db.write_session() as session:
            return jobs.report_progress(session, job_id, min(max(progress, 0.0), 1.0), message)

    def run() -> None:
        try:
            report(0.0, "started")
            result = work(report)
        except (JobCancelled, Cancelled):
            _finish(db, job_id, JobStatus.cancelled, "cancelled", None)
        except ServiceError as exc:
            _finish(db, job_id, JobStatus.failed, exc.message, None)
        except Exception as exc:
            log.exception("job %d failed", job_id)
            _finish(db, job_id, JobStatus.failed, f"{exc.__class__.__name__}: {exc}", None)
        else:
            _finish(db, job_id, JobStatus.succeeded, "done", result)

    thread = threading.Thread(target=run, name=f"job-{job_id}", daemon=True)
    thread.start()
    return thread


def _finish(db: Database, job_id: int, status: JobStatus, message: str, result: dict[str, Any] | None) -> None:
    with db.write_session() as session:
        jobs.finish_job(session, job_id, status, message, result)
