"""``textpnp trials run`` and ``textpnp trials task`` as a user runs them: a run killed mid-way resumes and ends
with exactly one finished trial per object; bad options are one-line errors; a work order writes its report."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from sqlalchemy import func, select

from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Dataset, Scene, Trial
from tests.conftest import TEXTPNP, Run
from tests.server.trial_bench import LAYOUT, trial_bench

pytestmark = pytest.mark.sqlite_only  # the store's own tests cover PostgreSQL; these run the physics

# three scenes of the small layout's clutter pair: a kill lands between scenes
THREE = {**LAYOUT, next(iter(LAYOUT)): [LAYOUT[next(iter(LAYOUT))][0]] * 3}


def _stored(database: Database) -> list[tuple[int, int, bool]]:
    with database.read_session() as session:
        return [tuple(r) for r in session.execute(select(Trial.scene_id, Trial.instance, Trial.retry))]  # type: ignore[misc]


def test_a_killed_run_resumes_and_ends_with_one_trial_per_object(
    textpnp: Run, tmp_path: Path, db_url: str, database: Database, blobs: BlobStore
) -> None:
    with database.write_session() as session:
        scenes = trial_bench(session, blobs, layout=THREE)
    objects = sum(len(v) for v in scenes.values())
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": db_url}
    args = [str(TEXTPNP), "trials", "run", "--benchmark", "simbench", "--method", "baseline", "--no-keyframes"]
    process = subprocess.Popen(args, env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not _stored(database) and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.2)
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    before = _stored(database)
    assert 0 < len({s for s, _, _ in before}) < len(scenes), "the kill must land between scenes"
    done = textpnp("trials", "run", "--benchmark", "simbench", "--method", "baseline", "--no-keyframes")
    assert "already done" in done.stdout
    after = _stored(database)
    firsts = [(s, i) for s, i, r in after if not r]
    assert len(firsts) == objects and len(set(firsts)) == objects
    assert set(before) <= set(after)
    with database.read_session() as session:
        assert session.scalar(select(func.count(Trial.id))) == len(after)
    table = textpnp("trials", "report", "--benchmark", "simbench", "--format", "json")
    rows = {r["label"]: r for r in json.loads(table.stdout)["rows"]}
    assert rows["Single-1"]["objects"] == 3


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--method", "sideways"], "--method"),
        (["--method", "baseline", "--subset", "clutter-9"], "error: --subset: 'clutter-9' is not a subset"),
        (["--method", "baseline", "--perception", "fcn"], "FCN perception needs the brand-name model"),
        (["--method", "baseline", "--workers", "2", "--scheduler", "tcp://x:1"], "error: --workers, --scheduler"),
    ],
)
def test_bad_run_options_are_one_line_errors(textpnp: Run, args: list[str], message: str) -> None:
    done = textpnp("trials", "run", "--benchmark", "simbench", *args, check=False)
    assert done.returncode != 0 and "Traceback" not in done.stderr
    assert message in done.stderr
    if args[1] != "sideways":  # typer's own usage errors aside, the error is a line of its own (not after the bar)
        assert any(
            line.startswith("error: ") and message.removeprefix("error: ") in line for line in done.stderr.splitlines()
        )


def test_a_work_order_writes_the_item_location_report(
    textpnp: Run, tmp_path: Path, database: Database, blobs: BlobStore
) -> None:
    with database.write_session() as session:
        trial_bench(session, blobs)
    order = tmp_path / "order.json"
    order.write_text(
        json.dumps(
            {
                "version": 1,
                "tote": {"benchmark": "simbench", "scene": "single-1-000"},
                "work_order": [{"item": 1, "bin": "A3"}],
            }
        )
    )
    out = tmp_path / "report.json"
    done = textpnp("trials", "task", str(order), "--out", str(out), "--method", "baseline")
    assert "1 of 1 item(s) placed" in done.stdout
    report = json.loads(out.read_text())
    assert {b["bin_id"]: b["contents"] for b in report["bins"]}["A3"] == ["demo-iris"]
    bad = textpnp("trials", "task", str(order), "--out", str(tmp_path / "no" / "r.json"), check=False)
    assert bad.returncode == 1 and "error: --out" in bad.stderr


def test_a_dask_cluster_runs_the_same_trials_as_the_local_process(
    textpnp: Run, database: Database, blobs: BlobStore
) -> None:
    """`--scheduler` sends the scenes to a Dask cluster (a local one with 2 worker processes): the same trials."""
    from distributed import LocalCluster

    with database.write_session() as session:
        trial_bench(session, blobs, "local")
        trial_bench(session, blobs, "dask")
    textpnp("trials", "run", "--benchmark", "local", "--method", "baseline", "--no-keyframes")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:  # type: ignore[no-untyped-call]
        out = textpnp(
            "trials",
            "run",
            "--benchmark",
            "dask",
            "--method",
            "baseline",
            "--no-keyframes",
            "--scheduler",
            cluster.scheduler_address,
        ).stdout
    assert "3 trial(s) run" in out
    with database.read_session() as session:
        rows = session.execute(
            select(Dataset.name, Scene.name, Trial.instance, Trial.retry, Trial.outcomes, Trial.final_place)
            .join(Scene, Scene.id == Trial.scene_id)
            .join(Dataset, Dataset.id == Scene.dataset_id)
            .order_by(Scene.name, Trial.instance, Trial.retry)
        ).all()
    by_benchmark: dict[str, list[tuple[object, ...]]] = {}
    for benchmark, *rest in rows:
        by_benchmark.setdefault(benchmark, []).append(tuple(rest))
    assert by_benchmark["local"] == by_benchmark["dask"] and len(by_benchmark["local"]) >= 3
    bad = textpnp(
        "trials", "run", "--benchmark", "dask", "--method", "active", "--scheduler", "tcp://127.0.0.1:1", check=False
    )
    assert bad.returncode == 1 and "--scheduler: cannot reach" in bad.stderr


def _cell_file(tmp_path: Path, real: bool) -> Path:
    """The paper's cell, its arms real on controllers nobody listens at (a loopback address) where ``real``."""
    import dataclasses

    from robot.cell_file import save_cell
    from robot.cell_spec import default_cell

    desc = default_cell()
    if real:
        arms = {role: dataclasses.replace(arm, backend="ur-rtde://127.0.0.9") for role, arm in desc.arms.items()}
        camera = dataclasses.replace(desc.camera, backend="realsense:000000000000")
        desc = dataclasses.replace(desc, arms=arms, camera=camera)
    path = tmp_path / ("real.toml" if real else "sim.toml")
    save_cell(desc, path)
    return path


@pytest.mark.parametrize(
    ("real", "args", "message"),
    [
        (False, ["--perception", "fcn", "--model", "1"], "error: --cell: its arms are simulated"),
        (True, [], "error: --perception: a real camera has no ground truth"),
        (True, ["--perception", "fcn", "--model", "1", "--workers", "2"], "error: --cell: a real cell runs one"),
        # checked before the hardware opens (opening it activates the gripper)
        (True, ["--perception", "fcn", "--model", "1"], "error: benchmark: no dataset named 'simbench'"),
    ],
)
def test_a_real_cell_run_refuses_what_it_cannot_do_in_one_line(
    textpnp: Run, tmp_path: Path, real: bool, args: list[str], message: str
) -> None:
    cell = _cell_file(tmp_path, real)
    done = textpnp(
        "trials", "run", "--benchmark", "simbench", "--method", "baseline", "--cell", str(cell), *args, check=False
    )
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert message in done.stderr, done.stderr


def test_a_real_cell_that_cannot_be_reached_is_named(tmp_path: Path) -> None:
    from robot.cell_file import load_cell
    from robot.hardware import BackendUnavailable
    from server.services.trials_real import open_hardware

    with (
        pytest.raises(BackendUnavailable, match=r"ur-rtde://127\.0\.0\.9"),
        open_hardware(load_cell(_cell_file(tmp_path, True))),
    ):
        pass
