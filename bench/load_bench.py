"""The labelling service under a realistic annotator load, measured with locust, on PostgreSQL and on SQLite.

1. Seeds the same data into a fresh PostgreSQL database and a fresh SQLite file (``bench/load_seed.py``): a
   dataset of rendered synthetic scenes (``--scenes`` × ``--views``, 3 objects each), ``--annotators`` annotators
   and ``--reviewers`` reviewers with views of their own, pre-labeller drafts on the reviewers' views, a pool of
   views without object labels for a pre-label run, and a small object model (``--train-steps``).
   Without ``--postgres-url`` a throw-away cluster is started with ``scripts/pg-temp``.
2. PostgreSQL: ``textpnp serve --workers 4`` and ``textpnp worker --concurrency 2`` (at SCHED_IDLE, its default;
   ``--no-idle``: at ``--nice 10`` only; ``--api-threads N`` sets ``TEXTPNP_API_THREADS`` of every API process);
   SQLite: one ``textpnp serve`` process that runs the jobs itself (two at once). When the load starts, a training
   job (``POST /api/v1/prelabel/train``, steps enough to outlast the run) and a pre-label run (``POST
   /api/v1/prelabel/run`` over the pool) are queued.
3. ``locust --headless`` (``bench/load_locustfile.py``) runs every person as a browser does: log in, browse the
   grid with its thumbnails, open a view in the editor, autosave vertex moves every 2 s; reviewers accept drafts
   and review their views. Users are spawned over ``--ramp`` seconds, then measured for ``--duration`` seconds.
4. Lost writes: every write the server acknowledged (label polygon, revision and status; view label-set revision
   and review status) is read back from the database once the server has stopped; one that differs from the
   last acknowledged state (and from a write still in flight when the load stopped) is lost.

Printed: per backend and request kind p50 / p99 (ms, the measured window), requests and errors (the whole run);
lost writes; the jobs' progress; then the targets, and whether each is met: ``autosave_p99_ms`` ≤ 100,
``page_p99_ms`` ≤ 200 (the HTML pages: ``grid`` and ``open``), ``errors`` 0, ``lost_writes`` 0. Targets on 2 cores.

    python bench/load_bench.py [--duration 90] [--ramp 15] [--annotators 50] [--reviewers 5] [--scenes 50]
        [--views 6] [--api-workers 4] [--api-threads 0] [--no-idle] [--no-jobs] [--backends postgresql,sqlite]
        [--postgres-url URL] [--keep DIR]

Processes are started in the bench's session (see ``Processes``); the load generator shares the cores with the
server, and ``locust_cpu_s`` says how much of them it took. Docs: docs/load.md.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import logging
import math
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import httpx
import numpy as np
from load_seed import Catalog, Seeded, SeedPlan, seed_catalogs
from sqlalchemy import create_engine, select, text
from sqlalchemy.engine import make_url

from server.db.engine import Database
from server.db.models import Label, Scene, View

log = logging.getLogger("load_bench")

ROOT = Path(__file__).resolve().parent.parent
LOCUSTFILE = Path(__file__).resolve().with_name("load_locustfile.py")
GRID_PAGE = 120  # views per dataset page (server/api/browse.py PAGE)
KINDS = ("grid", "open", "labels", "image", "autosave", "accept", "review", "jobs", "login")
PAGES = ("grid", "open")
TARGETS = {"autosave_p99_ms": 100.0, "page_p99_ms": 200.0, "errors": 0, "lost_writes": 0}
PROGRESS_S = 10.0


# ---------- processes ----------


class Processes:
    """Every process the bench starts, each in a process group of its own (killed as a group: uvicorn's workers go
    with their master) but in the bench's session, stopped in reverse order.

    The session matters: with the kernel's autogroup scheduling (``/proc/sys/kernel/sched_autogroup_enabled``),
    CPU is shared fairly between sessions first and by nice value only within one, so a job worker in a session of
    its own would take its full share whatever its ``--nice``; in one session with the API, as when both are
    started from one shell, its nice value yields the cores to the API processes."""

    def __init__(self) -> None:
        self.running: list[tuple[str, subprocess.Popen[bytes]]] = []

    def start(self, name: str, argv: list[str], env: dict[str, str], log_path: Path) -> subprocess.Popen[bytes]:
        with log_path.open("ab") as out:
            proc = subprocess.Popen(argv, env=env, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT, process_group=0)
        self.running.append((name, proc))
        log.debug("started %s (pid %d): %s", name, proc.pid, " ".join(argv))
        return proc

    def stop(self, proc: subprocess.Popen[bytes], grace_s: float = 30.0, signals: int = 1) -> None:
        """SIGTERM to its process group (``signals`` times, a second one for workers that finish their jobs
        first), then SIGKILL after ``grace_s``."""
        name = next((n for n, p in self.running if p is proc), str(proc.pid))
        for k in range(signals):
            if proc.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=grace_s if k == signals - 1 else grace_s / 2)
            except subprocess.TimeoutExpired:
                continue
        if proc.poll() is None:
            log.warning("%s did not stop: killing it", name)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        with contextlib.suppress(ProcessLookupError):  # what its group left behind (uvicorn's workers)
            os.killpg(proc.pid, signal.SIGKILL)
        self.running = [(n, p) for n, p in self.running if p is not proc]

    def stop_all(self) -> None:
        for _name, proc in reversed(list(self.running)):
            self.stop(proc, grace_s=10.0, signals=2)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _textpnp() -> str:
    return str(Path(sys.executable).with_name("textpnp"))


def _env(folder: Path, url: str, extra: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("TEXTPNP_")}
    env.update(
        {
            "TEXTPNP_DATA_DIR": str(folder),
            "TEXTPNP_DATABASE_URL": url,
            "TEXTPNP_BLOB_DIR": str(folder / "blobs"),
            **extra,
        }
    )
    return env


# ---------- PostgreSQL ----------


@contextlib.contextmanager
def fresh_postgres(given: str | None, keep: Path | None) -> Iterator[str]:
    """A URL of a new, empty database: in the server at ``given``, or in a throw-away cluster of scripts/pg-temp.
    With ``keep`` the database is dumped there (pg_dump) before it goes."""
    cluster: str | None = None
    if given is None:
        started = subprocess.run(
            [str(ROOT / "scripts" / "pg-temp"), "start"], capture_output=True, text=True, check=True, timeout=120
        )
        exports = dict(
            line.removeprefix("export ").split("=", 1) for line in started.stdout.splitlines() if "=" in line
        )
        cluster, given = exports["PG_TEMP_DIR"], exports["TEXTPNP_TEST_POSTGRES_URL"]
        log.info("postgresql: throw-away cluster in %s", cluster)
    name = f"textpnp_load_{os.getpid()}_{int(time.time())}"
    admin = create_engine(given, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as connection:
            connection.execute(text(f'CREATE DATABASE "{name}"'))
        url = make_url(given).set(database=name).render_as_string(hide_password=False)
        try:
            yield url
        finally:
            if keep is not None:
                _dump(url, keep / "postgresql.sql")
            if cluster is None and keep is None:
                with admin.connect() as connection:
                    connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    finally:
        admin.dispose()
        if cluster is not None:
            subprocess.run([str(ROOT / "scripts" / "pg-temp"), "stop", cluster], check=False, timeout=120)


def _dump(url: str, path: Path) -> None:
    parsed = make_url(url)
    pg_dump = shutil.which("pg_dump") or f"{os.environ.get('PGBIN', '/usr/lib/postgresql/15/bin')}/pg_dump"
    argv = [
        pg_dump,
        "-h",
        parsed.host or "127.0.0.1",
        "-p",
        str(parsed.port or 5432),
        "-U",
        parsed.username or "postgres",
    ]
    with path.open("wb") as out:
        done = subprocess.run([*argv, "-f", "-", parsed.database or ""], stdout=out, check=False, timeout=300)
    if done.returncode:
        log.warning("pg_dump failed (%d): the PostgreSQL data was not kept", done.returncode)


# ---------- one backend's run ----------


@dataclass
class Result:
    backend: str
    samples: dict[str, list[float]]
    requests: dict[str, int]
    failures: dict[str, int]
    failure_examples: list[str]
    lost: int
    checked: int
    lost_examples: list[str]
    jobs: dict[str, dict[str, Any]]
    window_s: float
    locust_cpu_s: float
    load_average: tuple[float, float]
    api_workers: int
    notes: list[str] = field(default_factory=list)

    def errors(self) -> int:
        return sum(self.failures.values())

    def p(self, kinds: tuple[str, ...], q: float) -> float | None:
        values = [v for k in kinds for v in self.samples.get(k, [])]
        return float(np.percentile(np.asarray(values), q)) if values else None


@dataclass(frozen=True)
class Backend:
    name: str
    url: str
    folder: Path
    seeded: Seeded
    api_workers: int
    job_workers: int


def _wait_ready(base: str, proc: subprocess.Popen[bytes], log_path: Path, workers: int, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"textpnp serve exited ({proc.returncode}); see {log_path}")
        ready = log_path.read_text(errors="replace").count("Application startup complete")
        try:
            up = httpx.get(f"{base}/login", timeout=2).status_code == 200
        except httpx.HTTPError:
            up = False
        if up and ready >= workers:
            return
        time.sleep(0.5)
    raise RuntimeError(f"textpnp serve was not ready after {timeout_s:.0f} s; see {log_path}")


def _plan_json(backend: Backend, views_in_order: list[int]) -> dict[str, Any]:
    seeded = backend.seeded
    return {
        "dataset_id": seeded.dataset_id,
        "password": seeded.password,
        "people": [{"name": p.name, "role": p.role, "views": p.views} for p in seeded.people],
        "grid_page": {str(v): k // GRID_PAGE for k, v in enumerate(views_in_order)},
    }


def _views_in_order(url: str, dataset_id: int) -> list[int]:
    db = Database(url)
    try:
        with db.read_session() as session:
            return list(
                session.scalars(
                    select(View.id)
                    .join(Scene, Scene.id == View.scene_id)
                    .where(Scene.dataset_id == dataset_id)
                    .order_by(View.id)
                )
            )
    finally:
        db.dispose()


def _locust_totals(csv_prefix: Path) -> tuple[int, int]:
    path = csv_prefix.with_name(csv_prefix.name + "_stats.csv")
    try:
        with path.open() as f:
            for row in csv.DictReader(f):
                if row.get("Name") == "Aggregated":
                    return int(row["Request Count"]), int(row["Failure Count"])
    except (OSError, ValueError, KeyError):
        pass
    return 0, 0


def _job_state(http: httpx.Client, job_id: int) -> dict[str, Any]:
    try:
        job = http.get(f"/api/v1/jobs/{job_id}", timeout=5).raise_for_status().json()
    except httpx.HTTPError as exc:
        return {"status": f"unreadable ({exc.__class__.__name__})", "progress": 0.0, "message": ""}
    return {k: job[k] for k in ("id", "kind", "status", "progress", "message", "result", "worker")}


def count_lost(url: str, record: dict[str, Any]) -> tuple[int, int, list[str]]:
    """Acknowledged writes whose stored state is neither the last acknowledged one nor a write in flight:
    (lost, checked, examples)."""

    def same(a: Any, b: Any) -> bool:
        if isinstance(a, list) and isinstance(b, list):
            return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
        if isinstance(a, float | int) and isinstance(b, float | int):
            return math.isclose(float(a), float(b), abs_tol=1e-6)
        return bool(a == b)

    def matches(stored: dict[str, Any], wanted: dict[str, Any]) -> bool:
        return all(same(stored[k], v) for k, v in wanted.items())

    labels: dict[str, dict[str, Any]] = record["labels"]
    views: dict[str, dict[str, Any]] = record["views"]
    label_pending: dict[str, list[dict[str, Any]]] = record["label_pending"]
    view_pending: dict[str, list[dict[str, Any]]] = record["view_pending"]
    lost: list[str] = []
    db = Database(url)
    try:
        with db.read_session() as session:
            rows = {
                r.id: {"polygon": r.polygon, "revision": r.revision, "status": r.status.value}
                for r in session.execute(
                    select(Label.id, Label.polygon, Label.revision, Label.status).where(
                        Label.id.in_([int(k) for k in labels])
                    )
                )
            }
            view_rows = {
                r.id: {"labels_revision": r.labels_revision, "review_status": r.review_status.value}
                for r in session.execute(
                    select(View.id, View.labels_revision, View.review_status).where(
                        View.id.in_([int(k) for k in views])
                    )
                )
            }
    finally:
        db.dispose()
    for key, wanted in labels.items():
        stored = rows.get(int(key))
        if stored is None:
            lost.append(f"label {key}: gone")
        elif not matches(stored, wanted) and not any(matches(stored, p) for p in label_pending.get(key, [])):
            lost.append(f"label {key}: stored revision {stored['revision']} {stored['status']}, acknowledged "
                        f"{wanted['revision']} {wanted['status']}")  # fmt: skip
    for key, wanted in views.items():
        stored = view_rows.get(int(key))
        if stored is None:
            lost.append(f"view {key}: gone")
        elif not matches(stored, wanted) and not any(
            matches(stored, {**wanted, **p}) for p in view_pending.get(key, [])
        ):
            lost.append(f"view {key}: stored {stored}, acknowledged {wanted}")
    return len(lost), len(labels) + len(views), lost[:20]


def run_backend(backend: Backend, args: argparse.Namespace, procs: Processes) -> Result:
    """Serve ``backend``, start its job workers, queue the jobs, run locust against it, stop it, count."""
    name, folder, seeded = backend.name, backend.folder, backend.seeded
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    sqlite = name == "sqlite"
    extra = {"TEXTPNP_JOB_CONCURRENCY": "2"} if sqlite else {"TEXTPNP_JOBS_IN_PROCESS": "false"}
    if args.api_threads:
        extra["TEXTPNP_API_THREADS"] = str(args.api_threads)
    env = _env(folder, backend.url, extra)
    serve_log = folder / "serve.log"
    argv = [_textpnp(), "serve", "--port", str(port), "--workers", str(backend.api_workers)]
    server = procs.start(f"{name} serve", argv, env, serve_log)
    workers = [
        procs.start(
            f"{name} worker {k}",
            [_textpnp(), "worker", "--concurrency", "2", "--nice", "10", "--idle" if args.idle else "--no-idle"],
            env,
            folder / f"worker{k}.log",
        )
        for k in range(backend.job_workers)
    ]
    _wait_ready(base, server, serve_log, backend.api_workers, timeout_s=180)
    log.info("%s: %d API process(es) on %s, %d job worker process(es)", name, backend.api_workers, base, len(workers))
    plan_path, out_path, csv_prefix = folder / "plan.json", folder / "acknowledged.json", folder / "locust"
    plan_path.write_text(json.dumps(_plan_json(backend, _views_in_order(backend.url, seeded.dataset_id))))
    total_s = args.ramp + args.duration
    users = len(seeded.people)
    http = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {seeded.admin_token}"}, timeout=30)
    try:
        # steps enough to outlast the run even on a quiet machine (the seed's training timed one under load);
        # whatever is left when the load stops is cancelled
        job_ids: dict[str, int] = {}
        if args.jobs:
            steps = max(100, math.ceil(4 * total_s / max(seeded.train_s_per_step, 0.05)))
            train = http.post(
                "/api/v1/prelabel/train",
                json={"dataset_id": seeded.dataset_id, "kind": "object", "steps": steps, "name": f"load-{name}"},
            )
            run = http.post("/api/v1/prelabel/run", json={"dataset_id": seeded.dataset_id, "model_id": seeded.model_id})
            job_ids["train"] = int(train.raise_for_status().json()["id"])
            job_ids["prelabel"] = int(run.raise_for_status().json()["id"])
            log.info("%s: queued training (%d steps) as job %d, pre-label run as job %d", name, steps,
                     job_ids["train"], job_ids["prelabel"])  # fmt: skip
        else:
            log.info("%s: no jobs (--no-jobs)", name)
        locust_argv = [
            sys.executable, "-m", "locust", "-f", str(LOCUSTFILE), "--headless",
            "-u", str(users), "-r", f"{users / max(args.ramp, 1):.3f}", "-t", f"{total_s}s",
            "--host", base, "--csv", str(csv_prefix), "--reset-stats", "--exit-code-on-error", "0",
            "--loglevel", "WARNING", "--load-plan", str(plan_path), "--load-out", str(out_path),
        ]  # fmt: skip
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        started = time.monotonic()
        locust = procs.start(f"{name} locust", locust_argv, dict(os.environ), folder / "locust.log")
        next_report = started + PROGRESS_S
        last_done, still_s, warned = -1, 0.0, False
        while locust.poll() is None:
            time.sleep(0.5)
            now = time.monotonic()
            if now - started > total_s + 120:
                log.warning("%s: locust overran its %d s: stopping it", name, total_s)
                procs.stop(locust, grace_s=15)
                break
            if now >= next_report:
                next_report += PROGRESS_S
                done, failed = _locust_totals(csv_prefix)
                states = {k: _job_state(http, v) for k, v in job_ids.items()}
                shown = ", ".join(f"{k} {s['status']} {100 * float(s['progress']):.0f} %" for k, s in states.items())
                shown = shown or "no jobs"
                phase = "ramp" if now - started < args.ramp else "measuring"
                log.info("%s: %3.0f/%d s (%s), %d requests, %d failed; %s; load %.1f", name, now - started,
                         total_s, phase, done, failed, shown, os.getloadavg()[0])  # fmt: skip
                still_s = still_s + PROGRESS_S if done == last_done and phase == "measuring" else 0.0
                last_done = done
                if still_s >= 20 and not warned:
                    warned = True
                    hint = f"`py-spy dump --subprocesses --pid {server.pid}` shows where"
                    log.warning("%s: no request finished for %.0f s: the server may be stuck (%s)", name, still_s, hint)
        procs.stop(locust, grace_s=30)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        locust_cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
        load = (os.getloadavg()[0], os.getloadavg()[1])
        jobs = {k: _job_state(http, v) for k, v in job_ids.items()}
        for key, job_id in job_ids.items():  # a training runs to its end on SIGTERM: cancel what still runs
            if jobs[key]["status"] in ("queued", "running"):
                with contextlib.suppress(httpx.HTTPError):
                    http.post(f"/api/v1/jobs/{job_id}/cancel", timeout=5)
    finally:
        http.close()
    for worker in workers:
        procs.stop(worker, grace_s=20, signals=2)
    procs.stop(server, grace_s=30)
    if not out_path.exists():
        raise RuntimeError(f"locust wrote no {out_path}; see {folder / 'locust.log'}")
    record = json.loads(out_path.read_text())
    lost, checked, lost_examples = count_lost(backend.url, record)
    notes = []
    locust_log = (folder / "locust.log").read_text(errors="replace")
    if "CPU usage above" in locust_log:
        notes.append("locust warned that its CPU usage was above 90 %: its timings include its own queueing")
    return Result(
        backend=name,
        samples=record["samples"],
        requests=record["requests"],
        failures=record["failures"],
        failure_examples=record["failure_examples"],
        lost=lost,
        checked=checked,
        lost_examples=lost_examples,
        jobs=jobs,
        window_s=float(record["window_s"]),
        locust_cpu_s=locust_cpu,
        load_average=load,
        api_workers=backend.api_workers,
        notes=notes,
    )


# ---------- figures ----------


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def print_result(r: Result) -> None:
    print(f"window.{r.backend}: {r.window_s:.0f} s measured ({r.api_workers} API process(es))")
    for kind in KINDS:
        n = r.requests.get(kind, 0)
        if not n:
            continue
        window = len(r.samples.get(kind, []))
        print(
            f"{r.backend}.{kind}: p50 {_ms(r.p((kind,), 50))} ms, p99 {_ms(r.p((kind,), 99))} ms, "
            f"{window} requests measured ({window / max(r.window_s, 1e-9):.1f}/s), {n} in all, "
            f"{r.failures.get(kind, 0)} errors"
        )
    print(f"{r.backend}.page: p50 {_ms(r.p(PAGES, 50))} ms, p99 {_ms(r.p(PAGES, 99))} ms (grid and open)")
    for job, state in r.jobs.items():
        message = str(state.get("message", ""))[:120]
        print(f"job_{job}_progress.{r.backend}: {float(state.get('progress', 0)):.2f} ({state['status']}: {message})")
    print(f"locust_cpu_s.{r.backend}: {r.locust_cpu_s:.1f} (the load generator, on the same cores)")
    print(f"load_average.{r.backend}: {r.load_average[0]:.1f} (1 min), {r.load_average[1]:.1f} (5 min) at the end")
    for note in r.notes:
        log.warning("%s: %s", r.backend, note)
    for example in r.failure_examples[:10]:
        log.warning("%s failed request: %s", r.backend, example)
    for example in r.lost_examples[:10]:
        log.warning("%s lost write: %s", r.backend, example)


def print_targets(results: list[Result]) -> None:
    for r in results:
        autosave, page = r.p(("autosave",), 99), r.p(PAGES, 99)
        figures: list[tuple[str, float | int | None, str]] = [
            ("autosave_p99_ms", autosave, _ms(autosave)),
            ("page_p99_ms", page, _ms(page)),
            ("errors", r.errors(), str(r.errors())),
            ("lost_writes", r.lost, f"{r.lost} (of {r.checked} acknowledged writes checked)"),
        ]
        for name, value, shown in figures:
            target = TARGETS[name]
            met = value is not None and value <= target
            bound = f"≤ {target:g}" if name.endswith("_ms") else f"{target:g}"
            print(f"{name}.{r.backend}: {shown} (target {bound}: {'met' if met else 'MISSED'})")


# ---------- main ----------


def _on_signal(_signum: int, _frame: FrameType | None) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # one stop at a time: the cleanup must not be interrupted
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=int, default=90, help="measured seconds after the ramp")
    parser.add_argument("--ramp", type=int, default=15, help="seconds over which the users start")
    parser.add_argument("--annotators", type=int, default=50)
    parser.add_argument("--reviewers", type=int, default=5)
    parser.add_argument("--scenes", type=int, default=50)
    parser.add_argument("--views", type=int, default=6, help="views per scene")
    parser.add_argument("--views-per-annotator", type=int, default=3)
    parser.add_argument("--views-per-reviewer", type=int, default=8)
    parser.add_argument("--train-steps", type=int, default=30, help="steps of the model trained before the load")
    parser.add_argument("--api-workers", type=int, default=4, help="API processes on PostgreSQL")
    parser.add_argument("--job-workers", type=int, default=1, help="`textpnp worker --concurrency 2` processes")
    parser.add_argument("--api-threads", type=int, default=0, help="TEXTPNP_API_THREADS (0: the default, 40)")
    parser.add_argument(
        "--idle", action=argparse.BooleanOptionalAction, default=True, help="job workers at SCHED_IDLE (the default)"
    )
    parser.add_argument(
        "--jobs",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="queue the training and the pre-label run when the load starts (--no-jobs: the load alone)",
    )
    parser.add_argument("--backends", default="postgresql,sqlite")
    parser.add_argument("--postgres-url", default=None, help="a PostgreSQL server to create the bench's database in")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keep", type=Path, help="keep the data, logs and CSVs in this new folder")
    parser.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args()
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(asctime)s %(message)s")
    for noisy in ("alembic", "httpx", "server", "OpenGL", "trimesh", "PIL"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    if not backends or set(backends) - {"postgresql", "sqlite"}:
        parser.error("--backends: postgresql, sqlite or both")
    print(f"cores: {os.cpu_count()} (load average {os.getloadavg()[0]:.1f} at the start)")
    if args.keep is not None:
        args.keep.mkdir(parents=True)
    folder = args.keep or Path(tempfile.mkdtemp(prefix="load-bench-"))
    for signum in (signal.SIGINT, signal.SIGTERM):  # also where a shell started the bench with SIGINT ignored
        signal.signal(signum, _on_signal)
    procs = Processes()
    try:
        with contextlib.ExitStack() as stack:
            urls = {}
            if "postgresql" in backends:
                urls["postgresql"] = stack.enter_context(fresh_postgres(args.postgres_url, args.keep))
            stack.callback(procs.stop_all)  # before the database goes
            if "sqlite" in backends:
                urls["sqlite"] = f"sqlite:///{folder / 'sqlite' / 'textpnp.db'}"
            for name in backends:
                (folder / name).mkdir(parents=True, exist_ok=True)
            plan = SeedPlan(
                scenes=args.scenes,
                views=args.views,
                annotators=args.annotators,
                reviewers=args.reviewers,
                views_per_annotator=args.views_per_annotator,
                views_per_reviewer=args.views_per_reviewer,
                train_steps=args.train_steps,
                seed=args.seed,
            )
            start = time.perf_counter()
            seeded = seed_catalogs([Catalog(urls[b], folder / b / "blobs") for b in backends], plan)
            first = seeded[0]
            print(
                f"seed: {first.views} views, {first.labels} labels, {len(first.people)} people "
                f"({args.annotators} annotators, {args.reviewers} reviewers), {len(first.pool_views)} views to "
                f"pre-label, {first.drafts_to_review} drafts to review, in {time.perf_counter() - start:.0f} s"
            )
            results = []
            for name, seeded_one in zip(backends, seeded, strict=True):
                workers = args.api_workers if name == "postgresql" else 1
                job_workers = args.job_workers if name == "postgresql" else 0
                backend = Backend(name, urls[name], folder / name, seeded_one, workers, job_workers)
                log.info("%s: load average %.1f before the run", name, os.getloadavg()[0])
                result = run_backend(backend, args, procs)
                print_result(result)
                results.append(result)
            print_targets(results)
    except KeyboardInterrupt:
        log.warning("interrupted: stopping every process the bench started")
        raise SystemExit(130) from None
    finally:
        procs.stop_all()
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)
        else:
            log.info("kept: %s", folder)


if __name__ == "__main__":
    main()
