"""Job workers in processes of their own: they run what the API queued, a killed one's job is failed or resumed
by another process once its heartbeats stop, a cancel from the API stops a job in another process."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import delete, func, select

from labeling.vocabulary import LabelKind, LabelSource
from server.api.app import create_app
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import JobStatus
from server.db.models import Job, Label, User, View
from server.job_worker import JobWorker
from server.services import jobs
from server.services.prelabel_models import import_model
from server.services.prelabel_run import prelabel_dataset
from server.settings import Settings
from tests.conftest import TEXTPNP, Tokens

FAST = {"job_heartbeat_s": 0.3, "job_stale_s": 1.5, "job_poll_s": 0.1}


@dataclass
class WorkerProcess:
    proc: subprocess.Popen[str]
    log: Path

    @property
    def name(self) -> str:
        return f"{socket.gethostname()}:{self.proc.pid}:worker"

    def output(self) -> str:
        return self.log.read_text()


@pytest.fixture
def fast_settings(settings: Settings) -> Settings:
    """The test's settings with heartbeats every 0.3 s and workers taken for dead after 1.5 s of silence; the
    API runs no jobs itself."""
    return settings.model_copy(update={**FAST, "jobs_in_process": False})


@pytest.fixture
def start_worker(tmp_path: Path, fast_settings: Settings) -> Iterator[Callable[..., WorkerProcess]]:
    """Start ``textpnp worker`` processes on this test's database and data folder; killed at the end."""
    started: list[WorkerProcess] = []
    env = {
        **os.environ,
        "TEXTPNP_DATA_DIR": str(fast_settings.data_dir),
        "TEXTPNP_DATABASE_URL": fast_settings.resolved_database_url,
        **{f"TEXTPNP_{k.upper()}": str(v) for k, v in FAST.items()},
    }

    def start(*args: str) -> WorkerProcess:
        log = tmp_path / f"worker-{len(started)}.log"
        with log.open("w") as out:
            proc = subprocess.Popen(
                [str(TEXTPNP), "worker", "--nice", "0", *(() if "--idle" in args else ("--no-idle",)), *args],
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
                text=True,
                cwd=tmp_path,
            )
        worker = WorkerProcess(proc, log)
        started.append(worker)
        _until(lambda: "job worker" in worker.output() or proc.poll() is not None, 60, worker.output)
        assert proc.poll() is None, worker.output()
        return worker

    yield start
    for worker in started:
        if worker.proc.poll() is None:
            worker.proc.kill()
        worker.proc.wait(10)


def _until(condition: Callable[[], Any], timeout_s: float, what: Callable[[], object] = lambda: "") -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if value := condition():
            return value
        time.sleep(0.05)
    raise AssertionError(f"not within {timeout_s} s: {what()}")


def _job(database: Database, job_id: int) -> Job:
    with database.read_session() as session:
        job = session.get(Job, job_id)
        assert job is not None
        return job


def _reviewer(database: Database) -> User:
    with database.read_session() as session:
        user = session.scalar(select(User).where(User.name == "rita"))
        assert user is not None
        return user


def _queue_training(database: Database, dataset_id: int) -> int:
    with database.write_session() as session:
        return jobs.create_job(
            session, "prelabel-train", {"dataset_id": dataset_id, "epochs": 400}, _reviewer(database)
        ).id


def _running_on(database: Database, job_id: int, worker: WorkerProcess, progress: float = 0.0) -> Job:
    def running() -> Job | None:
        job = _job(database, job_id)
        return job if job.status is JobStatus.running and job.progress > progress else None

    job: Job = _until(running, 180, lambda: (_job(database, job_id).message, worker.output()))
    assert job.worker == worker.name
    return job


@pytest.mark.sqlite_only  # the claim query is the only part that differs: tests/server/services/test_job_queue.py
def test_a_killed_workers_training_is_failed_by_another_process(
    database: Database, blobs: BlobStore, fast_settings: Settings, single_dataset: int, start_worker: Any
) -> None:
    worker = start_worker()
    job_id = _queue_training(database, single_dataset)
    _running_on(database, job_id, worker, progress=0.01)
    worker.proc.send_signal(signal.SIGKILL)
    worker.proc.wait(10)
    killed_at = time.monotonic()
    reaper = JobWorker(database, blobs, fast_settings, concurrency=0, role="api")
    _until(lambda: reaper.reap(), 30, lambda: _job(database, job_id).message)
    job = _job(database, job_id)
    assert job.status is JobStatus.failed and job.finished_at is not None
    assert job.message.startswith(f"{worker.name} stopped sending heartbeats (last ")
    assert job.message.endswith("cannot resume: start it again")
    assert time.monotonic() - killed_at >= 0.5  # not before its heartbeats could have stopped


@pytest.mark.sqlite_only
def test_a_dead_workers_prelabel_run_resumes_on_a_live_worker_where_it_stopped(
    database: Database,
    blobs: BlobStore,
    fast_settings: Settings,
    single_dataset: int,
    object_checkpoint: bytes,
    start_worker: Any,
) -> None:
    user = _reviewer(database)
    with database.write_session() as session:
        session.execute(delete(Label).where(Label.kind == LabelKind.object))  # every view waits for a draft
        model = import_model(session, blobs, object_checkpoint, "session model", None)
        total = session.scalar(select(func.count(View.id))) or 0
        job = jobs.create_job(session, "prelabel-run", {"dataset_id": single_dataset, "model_id": model.id}, user)
        job_id, model_id = job.id, model.id
        # a worker on another machine claims it, stores a first part of the drafts and dies
        claimed = jobs.claim_job(session, "lost-host:4242:worker")
        assert claimed is not None and claimed.id == job_id
    first = prelabel_dataset(database, blobs, single_dataset, model_id, user.id, lambda f, m: True, limit=10)
    assert first["views"] == 10
    worker = start_worker()
    reaper = JobWorker(database, blobs, fast_settings, concurrency=0, role="api")
    _until(lambda: reaper.reap(), 30, lambda: _job(database, job_id).message)
    done = _until(lambda: (j := _job(database, job_id)).status is JobStatus.succeeded and j, 180, worker.output)
    assert (done.attempts, done.worker) == (2, worker.name)
    assert done.result is not None and done.result["views"] == total - 10  # only what the dead worker left
    with database.read_session() as session:
        drafted = session.scalars(
            select(Label.view_id).where(Label.source == LabelSource.prelabel, Label.kind == LabelKind.object)
        ).all()
    assert len(set(drafted)) == total  # every view drafted, by one run or the other


def test_a_cancel_through_the_api_stops_a_job_in_a_worker_process(
    fast_settings: Settings, database: Database, tokens: Tokens, single_dataset: int, start_worker: Any
) -> None:
    worker = start_worker()
    with TestClient(create_app(fast_settings, database)) as client:
        headers = Tokens.header(tokens.reviewer)
        started = client.post(
            "/api/v1/prelabel/train", json={"dataset_id": single_dataset, "epochs": 400}, headers=headers
        )
        assert started.status_code == 202, started.text
        job_id = started.json()["id"]
        assert started.json()["status"] == "queued" and started.json()["message"] == jobs.WAITING
        _running_on(database, job_id, worker, progress=0.01)
        seen = client.get(f"/api/v1/jobs/{job_id}", headers=headers).json()
        assert seen["worker"] == worker.name and seen["heartbeat_at"] is not None
        assert client.post(f"/api/v1/jobs/{job_id}/cancel", headers=headers).status_code == 200
        _until(lambda: _job(database, job_id).status is JobStatus.cancelled, 120, worker.output)
        assert client.get("/api/v1/models", headers=headers).json()["count"] == 0
    assert worker.proc.poll() is None  # the worker lives on, ready for the next job
    worker.proc.send_signal(signal.SIGTERM)
    assert worker.proc.wait(30) == 0
    assert "stopped" in worker.output()


@pytest.mark.sqlite_only
@pytest.mark.sqlite_only
def test_a_worker_runs_at_idle_priority_unless_told_not_to(start_worker: Any) -> None:
    idle, normal = start_worker("--idle"), start_worker()
    assert os.sched_getscheduler(idle.proc.pid) == os.SCHED_IDLE
    assert os.sched_getscheduler(normal.proc.pid) == os.SCHED_OTHER


def test_the_worker_refuses_an_unknown_kind(textpnp: Any) -> None:
    done = textpnp("worker", "--kind", "exprot", check=False)
    assert done.returncode == 1
    assert "--kind: unknown job kind(s) exprot; known: export, prelabel-run, prelabel-train" in done.stderr
