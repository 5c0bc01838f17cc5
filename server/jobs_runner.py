"""Run one job's work in this thread, with a heartbeat thread beside it, recording status, progress and result.

The CLI runs its own jobs this way (as worker ``host:pid:cli``), and so does every thread of a job worker
(:mod:`server.job_worker`) for the jobs it claimed.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from collections.abc import Callable
from typing import Any

from server.db.engine import Database
from server.db.enums import JobStatus
from server.services import jobs
from server.services.errors import Cancelled, Conflict, ServiceError

log = logging.getLogger(__name__)

Report = Callable[[float, str], bool]
Work = Callable[[Report], dict[str, Any]]
HEARTBEAT_S = 2.0


def worker_name(role: str) -> str:
    """``host:pid:role``: who runs a job, as stored in ``jobs.worker`` and shown to users."""
    return f"{socket.gethostname()}:{os.getpid()}:{role}"


class _Heartbeat(threading.Thread):
    """Beats for one job every ``interval`` s until stopped; notes when the job was taken from this worker."""

    def __init__(self, db: Database, job_id: int, worker: str, interval: float) -> None:
        super().__init__(name=f"heartbeat-{job_id}", daemon=True)
        self.db, self.job_id, self.worker, self.interval = db, job_id, worker, interval
        self.done = threading.Event()
        self.lost = False

    def run(self) -> None:
        while not self.done.wait(self.interval):
            try:
                with self.db.write_session() as session:
                    self.lost = bool(jobs.heartbeat(session, [self.job_id], self.worker))
            except Exception:  # a busy database must not kill the beat: the next one may pass
                log.exception("job %d: heartbeat failed", self.job_id)
            if self.lost:
                log.warning("job %d was taken from %s: stopping it", self.job_id, self.worker)
                return


def run_job(
    db: Database,
    job_id: int,
    work: Work,
    on_progress: Callable[[float, str], None] | None = None,
    *,
    worker: str | None = None,
    claimed: bool = False,
    heartbeat_s: float = HEARTBEAT_S,
    stop: threading.Event | None = None,
) -> tuple[JobStatus, Any]:
    """Run ``work(report)`` now and record how it ended.

    ``report(progress, message)`` records progress in [0, 1] in its own short transaction and returns False once a
    cancel was requested (from any process), once this worker lost the job, or once ``stop`` is set (this worker is
    shutting down: the job goes back to the queue to resume elsewhere); ``work`` then raises Cancelled. ``work``
    must not hold a write transaction while it reports. A job not yet ``claimed`` is first marked running by
    ``worker`` (default ``host:pid:cli``). Returns the job's status and result (the error message when it failed);
    a KeyboardInterrupt cancels the job and is raised again."""
    worker = worker or worker_name("cli")
    if not claimed:
        with db.write_session() as session:
            jobs.start_job_here(session, job_id, worker)
    beat = _Heartbeat(db, job_id, worker, heartbeat_s)
    beat.start()

    def report(progress: float, message: str) -> bool:
        progress = min(max(progress, 0.0), 1.0)
        if on_progress is not None:
            on_progress(progress, message)
        if beat.lost or (stop is not None and stop.is_set()):
            return False
        with db.write_session() as session:
            return jobs.report_progress(session, job_id, progress, message, worker)

    def finish(status: JobStatus, message: str, result: dict[str, Any] | None) -> bool:
        try:
            with db.write_session() as session:
                jobs.finish_job(session, job_id, status, message, result, worker)
        except Conflict as exc:  # taken for dead meanwhile: the job belongs to its new worker now
            log.warning("job %d: its end (%s) not recorded: %s", job_id, status.value, exc.message)
            return False
        return True

    try:
        report(0.0, "started")
        result = work(report)
    except Cancelled as exc:
        if beat.lost:
            return JobStatus.failed, f"job {job_id} was taken from {worker}"
        if stop is not None and stop.is_set():
            with db.write_session() as session:
                jobs.requeue(session, job_id, worker, f"{worker} stopped; queued again to resume")
            return JobStatus.queued, None
        finish(JobStatus.cancelled, str(exc) or "cancelled", None)
        return JobStatus.cancelled, None
    except KeyboardInterrupt:
        finish(JobStatus.cancelled, "interrupted", None)
        raise
    except ServiceError as exc:
        finish(JobStatus.failed, exc.message, None)
        return JobStatus.failed, exc.message
    except Exception as exc:
        log.exception("job %d failed", job_id)
        finish(JobStatus.failed, f"{exc.__class__.__name__}: {exc}", None)
        return JobStatus.failed, f"{exc.__class__.__name__}: {exc}"
    finally:
        beat.done.set()
    if not finish(JobStatus.succeeded, "done", result):
        return JobStatus.failed, f"job {job_id} was taken from {worker}"
    return JobStatus.succeeded, result
