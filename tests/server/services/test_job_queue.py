"""The job queue: claims are exclusive across processes, heartbeats keep a job, the reaper fails or requeues."""

from __future__ import annotations

import multiprocessing
from datetime import UTC, datetime, timedelta

from sqlalchemy import update

from server.db.engine import Database
from server.db.enums import JobStatus
from server.db.models import Job, User
from server.services import jobs
from server.services.errors import Conflict


def _claim_all(url: str, worker: str, out: multiprocessing.Queue) -> None:  # type: ignore[type-arg]
    """In another process: claim queued jobs one by one until none is left, finishing each."""
    db = Database(url)
    claimed = []
    while True:
        with db.write_session() as session:
            job = jobs.claim_job(session, worker)
            if job is None:
                break
            claimed.append(job.id)
            jobs.finish_job(session, job.id, JobStatus.succeeded, "done", {"by": worker}, worker)
    db.dispose()
    out.put((worker, claimed))


def _queue(database: Database, n: int, kind: str = "export") -> list[int]:
    with database.write_session() as session:
        return [jobs.create_job(session, kind, {"n": i}, None).id for i in range(n)]


def test_two_worker_processes_never_claim_the_same_job(database: Database, db_url: str) -> None:
    queued = _queue(database, 60)
    spawn = multiprocessing.get_context("spawn")
    results = spawn.Queue()
    procs = [spawn.Process(target=_claim_all, args=(db_url, f"w{i}", results)) for i in range(3)]
    for p in procs:
        p.start()
    claimed = dict(results.get(timeout=120) for _ in procs)
    for p in procs:
        p.join(30)
    every = [job_id for ids in claimed.values() for job_id in ids]
    assert sorted(every) == queued  # each job exactly once
    with database.read_session() as session:
        rows = {j.id: j for j in session.query(Job)}
    assert all(rows[i].status is JobStatus.succeeded and rows[i].attempts == 1 for i in queued)
    assert all(rows[i].result == {"by": w} for w, ids in claimed.items() for i in ids)


def test_claims_take_the_oldest_job_of_the_asked_kinds(database: Database) -> None:
    (first_export,) = _queue(database, 1, "export")
    (training,) = _queue(database, 1, "prelabel-train")
    _queue(database, 1, "export")
    with database.write_session() as session:
        job = jobs.claim_job(session, "w", kinds=["prelabel-train"])
        assert job is not None and job.id == training and job.status is JobStatus.running
        assert (job.worker, job.attempts) == ("w", 1) and job.heartbeat_at is not None
        job = jobs.claim_job(session, "w")
        assert job is not None and job.id == first_export
        assert jobs.claim_job(session, "w", kinds=["prelabel-run"]) is None


def test_cancel_of_a_queued_job_ends_it_before_any_worker(database: Database, admin_user: User) -> None:
    with database.write_session() as session:
        job = jobs.create_job(session, "export", {}, admin_user)
        assert job.message == jobs.WAITING
        cancelled = jobs.request_cancel(session, job.id, admin_user)
        assert cancelled.status is JobStatus.cancelled and cancelled.finished_at is not None
        assert jobs.claim_job(session, "w") is None


def _age_heartbeat(database: Database, job_id: int, seconds: float) -> None:
    with database.write_session() as session:
        old = datetime.now(UTC) - timedelta(seconds=seconds)
        session.execute(update(Job).where(Job.id == job_id).values(heartbeat_at=old))
        session.commit()


def test_the_reaper_fails_what_cannot_resume_and_requeues_what_can(database: Database) -> None:
    train, run, fresh = (_queue(database, 1, k)[0] for k in ("prelabel-train", "prelabel-run", "export"))
    with database.write_session() as session:
        for _ in range(3):
            jobs.claim_job(session, "dead-host:1:worker")
    _age_heartbeat(database, train, 60)
    _age_heartbeat(database, run, 60)
    with database.write_session() as session:
        reaped = jobs.reap_stale_jobs(session, timedelta(seconds=20), resumable={"prelabel-run", "export"})
        assert {(r.job_id, r.resumed) for r in reaped} == {(train, False), (run, True)}
        rows = {j.id: j for j in session.query(Job)}
    assert rows[train].status is JobStatus.failed
    assert rows[train].message.startswith("dead-host:1:worker stopped sending heartbeats (last ")
    assert rows[train].message.endswith("cannot resume: start it again")
    assert rows[run].status is JobStatus.queued and rows[run].worker is None
    assert rows[fresh].status is JobStatus.running  # its heartbeat is recent: alive
    # the dead worker wakes up: it owns nothing any more and may not overwrite the outcome
    with database.write_session() as session:
        assert jobs.heartbeat(session, [train, run, fresh], "dead-host:1:worker") == {train, run}
        assert jobs.report_progress(session, run, 0.5, "late", "dead-host:1:worker") is False
    with database.write_session() as session:
        try:
            jobs.finish_job(session, train, JobStatus.succeeded, "late", {}, "dead-host:1:worker")
        except Conflict as exc:
            assert "no longer run by dead-host:1:worker" in exc.message
        else:
            raise AssertionError("a worker taken for dead finished a job")


def test_a_job_that_keeps_killing_its_workers_fails_after_its_attempts(database: Database) -> None:
    (run,) = _queue(database, 1, "prelabel-run")
    for attempt in range(1, 4):
        with database.write_session() as session:
            job = jobs.claim_job(session, f"w{attempt}")
            assert job is not None and job.attempts == attempt
        _age_heartbeat(database, run, 60)
        with database.write_session() as session:
            (reaped,) = jobs.reap_stale_jobs(session, timedelta(seconds=20), {"prelabel-run"}, max_attempts=3)
        assert reaped.resumed is (attempt < 3)
    with database.read_session() as session:
        job = session.get(Job, run)
        assert job is not None and job.status is JobStatus.failed and job.message.endswith("3 attempts")
