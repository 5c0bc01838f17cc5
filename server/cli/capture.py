"""``textpnp capture plan``: the 31-view plan of a tote, its reachability per view, and a picture of it."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from capture.cell import DEFAULT_TOTE_POSITION_MM, Cell
from capture.plan import DEFAULT_RADIUS_MM, plan_views
from server.cli import common

app = typer.Typer(help="Capture: a UR5 with a wrist RGB-D camera takes 31 views of a tote.", no_args_is_help=True)


def _tote(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise common.fail(f"--tote: expected X,Y,Z in mm (numbers), got {text!r}") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise common.fail(f"--tote: expected three finite numbers X,Y,Z in mm, got {text!r}")
    return values[0], values[1], values[2]


@app.command("plan")
def plan(
    tote: Annotated[
        str, typer.Option(help="Centre of the tote's floor in the arm's base frame, X,Y,Z in mm.")
    ] = ",".join(f"{v:g}" for v in DEFAULT_TOTE_POSITION_MM),
    radius: Annotated[float, typer.Option(help="Camera stand-off from the aim point (mm).")] = DEFAULT_RADIUS_MM,
    out: Annotated[Path | None, typer.Option(help="Draw the plan into this PNG file.")] = None,
) -> None:
    """Plan the 31 views over a tote: reachability per view (joint limits, clearance), the tour's joint travel."""
    if not (math.isfinite(radius) and radius > 0):
        raise common.fail(f"--radius: must be a positive number of mm, got {radius:g}")
    cell = Cell(tote_mm=_tote(tote))
    view_plan = plan_views(cell, radius)
    for v in view_plan.views:
        head = f"view {v.index:2d}  (cap vertex {v.sphere_index:2d}, elevation {v.elevation_deg:4.1f}°, "
        head += f"azimuth {v.azimuth_deg:5.1f}°)"
        if v.joints is not None:
            joints = " ".join(f"{a:7.1f}" for a in np.degrees(v.joints))
            typer.echo(f"{head}  reachable    joints° {joints}")
        else:
            typer.echo(f"{head}  UNREACHABLE  {v.reason}")
    typer.echo(
        f"{len(view_plan.reachable)}/{len(view_plan.views)} views reachable; joint travel from home "
        f"{math.degrees(view_plan.travel_rad):.0f}° (largest joint per move), "
        f"{math.degrees(view_plan.travel_sum_rad):.0f}° (all joints)"
    )
    if out is not None:
        from capture.draw import draw_plan

        if not out.parent.is_dir():
            raise common.fail(f"--out: folder {str(out.parent)!r} does not exist")
        draw_plan(view_plan, out)
        typer.echo(f"plan drawn: {out}")


@app.command("run")
def run(
    scene: Annotated[str, typer.Option(help="Scene name; a re-run completes its missing views.")],
    dataset: Annotated[str, typer.Option(help="Dataset name; created when missing (kind virtual train).")],
    sim: Annotated[bool, typer.Option("--sim", help="Use the simulated cell (the only backend so far).")] = False,
    seed: Annotated[int, typer.Option(help="Seed of the simulated scene (a resumed scene keeps its own).")] = 0,
    objects: Annotated[int, typer.Option(help="Products settled in the simulated tote.")] = 3,
    drop_rate: Annotated[float, typer.Option(help="Share of frames the simulated camera drops, in [0, 1).")] = 0.0,
    retries: Annotated[int, typer.Option(help="Extra tries of a view after a dropped frame or a failed move.")] = 2,
    protective_stop: Annotated[
        list[int] | None,
        typer.Option(help="Simulate a protective stop on this arm move (0-based; repeatable), to try the pause."),
    ] = None,
) -> None:
    """Capture one scene of 31 views into the catalog, resuming where a previous run stopped."""
    from tqdm import tqdm

    from server.services.capture import SimCaptureRequest, capture_sim_scene

    if not sim:
        raise common.fail("--sim: only the simulated cell exists so far (the ur-rtde and RealSense backends to come)")
    common.checked_name(dataset, "--dataset")
    common.checked_name(scene, "--scene")
    request = SimCaptureRequest(
        dataset, scene, seed, objects, drop_rate, retries, protective_stop_on_moves=frozenset(protective_stop or ())
    )
    s = common.settings()
    common.upgrade(s)
    db = common.database(s)
    bar = tqdm(unit="view", desc=f"capture {scene}")
    start, first = time.perf_counter(), -1

    def progress(stored: int, total: int) -> None:
        nonlocal first
        bar.total = total
        first = stored if first < 0 else first
        bar.update(stored - bar.n)
        elapsed = time.perf_counter() - start
        bar.set_postfix_str(f"{(stored - first) / elapsed:.2f} views/s" if elapsed > 0 else "")

    def confirm(reason: str) -> bool:
        bar.clear()
        return typer.confirm(f"{reason}. Is the cell safe: unlock the arm and go on?", default=False)

    try:
        with db.write_session() as session:
            report = common.run(
                capture_sim_scene,
                session,
                common.blobs(s),
                request,
                common.admin_user(session),
                confirm=confirm,
                progress=progress,
            )
    finally:
        bar.close()
        db.dispose()
    typer.echo(
        f"scene {scene} of dataset {dataset}: {report.views_taken} view(s) taken, {len(report.missing)} missing, "
        f"{report.views_skipped} already stored; {report.mean_seconds_per_view:.2f} s per view, "
        f"{report.seconds:.1f} s in all"
    )
    for index, reason in report.missing:
        typer.echo(f"  view {index:2d} missing: {reason}")
    if report.labels_dropped:
        typer.echo(f"{report.labels_dropped} label(s) refused by the label checks (see the log)")
    if report.stopped:
        typer.echo(f"stopped: {report.stopped}; run the same command again to take the remaining views")
        raise typer.Exit(2)
