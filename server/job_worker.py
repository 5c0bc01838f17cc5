"""A job worker: threads that claim queued jobs from the database and run them, and a reaper for dead workers.

``textpnp worker`` runs one in its own process; the API process runs one too when it runs jobs itself (SQLite by
default), or a reaper alone (``concurrency=0``) so that the jobs of a killed worker are failed or resumed even when
no other worker is alive. Any number of workers on any number of machines share one queue: claims are exclusive
(:func:`server.services.jobs.claim_job`), cancels travel through the database, and a worker that stops sending
heartbeats for ``settings.job_stale_s`` loses its running jobs.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Collection
from datetime import timedelta

from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import JobStatus
from server.job_kinds import KINDS, RESUMABLE, build_work
from server.jobs_runner import run_job, worker_name
from server.services import jobs
from server.services.errors import ServiceError
from server.settings import Settings

log = logging.getLogger(__name__)


class JobWorker:
    """``concurrency`` threads running jobs of ``kinds`` (default: every kind) plus one reaper thread.

    :meth:`stop` stops claiming; jobs of resumable kinds then stop at their next progress report and go back to
    the queue, the others run to their end (``drain``) or are left to the reaper of another process."""

    def __init__(
        self,
        db: Database,
        blobs: BlobStore,
        settings: Settings,
        concurrency: int = 1,
        role: str = "worker",
        kinds: Collection[str] | None = None,
    ) -> None:
        if concurrency < 0:
            raise ValueError("concurrency must be at least 0")
        unknown = set(kinds or ()) - set(KINDS)
        if unknown:
            raise ValueError(f"unknown job kinds {sorted(unknown)}: known {sorted(KINDS)}")
        self.db, self.blobs, self.settings = db, blobs, settings
        self.name = worker_name(role)
        self.kinds = tuple(kinds) if kinds else tuple(KINDS)
        self.stopping = threading.Event()
        self._wake = threading.Condition()
        self._pending_wakes = 0
        self._threads = [
            threading.Thread(target=self._run, name=f"{role}-{i}", daemon=True) for i in range(concurrency)
        ]
        self._threads.append(threading.Thread(target=self._reap, name=f"{role}-reaper", daemon=True))
        self.running: dict[int, str] = {}  # job id → kind, for display
        self._lock = threading.Lock()

    def start(self) -> JobWorker:
        for thread in self._threads:
            thread.start()
        log.info("job worker %s: %d thread(s) for %s", self.name, len(self._threads) - 1, ", ".join(self.kinds))
        return self

    def wake(self) -> None:
        """A job was queued in this process: look now instead of at the next poll."""
        with self._wake:
            self._pending_wakes += 1
            self._wake.notify()

    def stop(self, drain: float | None = 0.0) -> None:
        """Stop claiming and ask resumable jobs to give themselves back; wait up to ``drain`` s (None: until
        every job ended) for the running ones."""
        self.stopping.set()
        with self._wake:
            self._wake.notify_all()
        for thread in self._threads:
            thread.join(drain)

    def _sleep(self, seconds: float) -> None:
        with self._wake:
            if self._pending_wakes == 0 and not self.stopping.is_set():
                self._wake.wait(seconds)
            self._pending_wakes = max(0, self._pending_wakes - 1)

    def _run(self) -> None:
        while not self.stopping.is_set():
            try:
                ran = self.run_one()
            except Exception:  # the database was away: keep the thread, try again after a poll
                log.exception("job worker %s: claiming failed", self.name)
                ran = False
            if not ran:
                self._sleep(self.settings.job_poll_s)

    def run_one(self) -> bool:
        """Claim one queued job and run it to its end in this thread; False when none was queued."""
        with self.db.write_session() as session:
            job = jobs.claim_job(session, self.name, self.kinds)
            if job is None:
                return False
            job_id, kind = job.id, job.kind
            log.info("job %d (%s): claimed by %s, attempt %d", job_id, kind, self.name, job.attempts)
            try:
                work = build_work(self.db, self.blobs, self.settings, job)
            except ServiceError as exc:
                jobs.finish_job(session, job_id, JobStatus.failed, exc.message, None, self.name)
                log.warning("job %d (%s): not started: %s", job_id, kind, exc.message)
                return True
        with self._lock:
            self.running[job_id] = kind
        try:
            status, _ = run_job(
                self.db,
                job_id,
                work,
                worker=self.name,
                claimed=True,
                heartbeat_s=self.settings.job_heartbeat_s,
                stop=self.stopping if kind in RESUMABLE else None,
            )
        finally:
            with self._lock:
                self.running.pop(job_id, None)
        log.info("job %d (%s): %s", job_id, kind, status.value)
        return True

    def _reap(self) -> None:
        interval = max(0.2, min(self.settings.job_stale_s / 4, 5.0))
        while not self.stopping.wait(interval):
            try:
                self.reap()
            except Exception:
                log.exception("job worker %s: reaping failed", self.name)

    def reap(self) -> list[jobs.Reaped]:
        """Fail or queue again the jobs of workers whose heartbeats stopped; returns what it did."""
        with self.db.write_session() as session:
            reaped = jobs.reap_stale_jobs(
                session, timedelta(seconds=self.settings.job_stale_s), RESUMABLE, self.settings.job_max_attempts
            )
        for r in reaped:
            what = "queued again" if r.resumed else "failed"
            log.warning("job %d (%s): %s stopped sending heartbeats: %s", r.job_id, r.kind, r.worker, what)
            if r.resumed:
                self.wake()
        return reaped
