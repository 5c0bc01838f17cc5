"""``textpnp worker``: a job worker process (claims queued jobs from the database and runs them)."""

from __future__ import annotations

import logging
import os
import signal
import threading
from types import FrameType
from typing import Annotated

import typer

from server.cli import common
from server.job_kinds import KINDS
from server.job_worker import JobWorker

log = logging.getLogger(__name__)


def worker(
    concurrency: Annotated[int, typer.Option(min=1, max=64, help="Jobs this process runs at once.")] = 1,
    kind: Annotated[
        list[str] | None,
        typer.Option(help=f"Only jobs of this kind (repeatable): {', '.join(sorted(KINDS))}. Default: every kind."),
    ] = None,
    nice: Annotated[
        int,
        typer.Option(
            min=0,
            max=19,
            help="Lower this process's CPU priority by this much, so that API workers on the same "
            "machine keep answering while it trains (0: as the shell started it).",
        ),
    ] = 10,
    idle: Annotated[
        bool,
        typer.Option(
            help="Run at the kernel's idle priority (SCHED_IDLE, Linux): jobs take only the CPU time that "
            "nothing else on the machine wants, and an API request preempts them at once.",
        ),
    ] = True,
) -> None:
    """Run queued jobs (exports, training, pre-labelling) until stopped.

    Ctrl-C or SIGTERM stops claiming: pre-label runs and exports go back to the queue at their next progress
    report (another worker resumes them), a training runs to its end; a second Ctrl-C exits at once (its jobs
    are then failed or resumed by another process once their heartbeats stop)."""

    s = common.settings()
    unknown = sorted(set(kind or ()) - set(KINDS))
    if unknown:
        raise common.fail(f"--kind: unknown job kind(s) {', '.join(unknown)}; known: {', '.join(sorted(KINDS))}")
    common.run(common.upgrade, s)
    _lower_priority(nice, idle)
    db = common.database(s)
    job_worker = JobWorker(db, common.blobs(s), s, concurrency, role="worker", kinds=kind).start()
    stopped = threading.Event()

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        if stopped.is_set():
            log.warning("second stop signal: exiting now, running jobs left to the reaper")
            os._exit(130)
        stopped.set()
        log.info("stopping: no new jobs; resumable jobs go back to the queue, the others run to their end")

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    typer.echo(f"job worker {job_worker.name}: {concurrency} at once, kinds {', '.join(job_worker.kinds)}")
    stopped.wait()
    job_worker.stop(drain=None)
    db.dispose()
    typer.echo(f"job worker {job_worker.name} stopped")


def _lower_priority(nice: int, idle: bool) -> None:
    """Before any thread starts (threads inherit both). A nice value weighs this process against the others of
    its session only (the kernel's autogroup shares CPU between sessions first), and under it a woken API request
    can still wait a slice; SCHED_IDLE is preempted by any normal task at once."""
    if nice:
        os.nice(nice)
    if idle:
        if not hasattr(os, "SCHED_IDLE"):
            log.warning("--idle: this system has no SCHED_IDLE; running at nice %d only", nice)
            return
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
