"""``textpnp capture plan``: the 31-view plan of a tote, its reachability per view, and a picture of it."""

from __future__ import annotations

import math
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
