"""``textpnp benchmark``: the benchmark database (the paper's six test subsets) built in simulation, and the
per-subset counts of any benchmark dataset beside the paper's."""

from __future__ import annotations

import json
from typing import Annotated

import typer
from tqdm import tqdm

from server.cli import common
from server.services.benchmark import SubsetCounts, benchmark_status, build_benchmark

app = typer.Typer(help="The benchmark database of the brand-name paper (Table II / III).", no_args_is_help=True)


def _table(rows: list[SubsetCounts]) -> list[str]:
    out = [f"{'subset':<14}{'scenes':>8}{'paper':>7}{'objects':>9}{'paper':>7}{'visible BN':>12}{'paper':>7}{'Δ':>8}"]
    for r in rows:
        out.append(
            f"{r.subset.value:<14}{r.scenes:>8}{r.paper_scenes:>7}{r.objects:>9}{r.paper_objects:>7}"
            f"{r.visible_brandnames:>12}{r.paper_visible_brandnames:>7}{r.visible_deviation:>+8.1%}"
        )
    totals = [sum(getattr(r, f) for r in rows) for f in ("scenes", "paper_scenes", "objects", "paper_objects")]
    visible = sum(r.visible_brandnames for r in rows), sum(r.paper_visible_brandnames for r in rows)
    out.append(f"{'total':<14}{totals[0]:>8}{totals[1]:>7}{totals[2]:>9}{totals[3]:>7}{visible[0]:>12}{visible[1]:>7}")
    return out


def _json(rows: list[SubsetCounts]) -> str:
    return json.dumps(
        {
            r.subset.value: {
                "scenes": r.scenes,
                "objects": r.objects,
                "visible_brandnames": r.visible_brandnames,
                "paper": {
                    "scenes": r.paper_scenes,
                    "objects": r.paper_objects,
                    "visible_brandnames": r.paper_visible_brandnames,
                },
            }
            for r in rows
        },
        indent=2,
    )


@app.command()
def build(
    dataset: Annotated[str, typer.Option(help="Benchmark dataset name; created when missing.")],
    seed: Annotated[int, typer.Option(help="Seed of the scenes (a re-run with the same seed adds nothing).")] = 0,
    products: Annotated[
        str | None, typer.Option(help="Comma-separated product slugs to draw from (default: every textured one).")
    ] = None,
    scale: Annotated[float, typer.Option(help="Fraction of the paper's scene counts, for quick builds.")] = 1.0,
    workers: Annotated[int, typer.Option(help="Rendering processes (the same scenes with any number).", min=1)] = 1,
) -> None:
    """Generate Single-1, Duplicated-2, Multiple-2 and Clutter-3/5/7 with one overhead view per scene and accepted
    labels, choosing scenes so that each subset's visible brand names come close to the paper's."""
    common.checked_name(dataset, "--dataset")
    slugs = [p.strip() for p in products.split(",") if p.strip()] if products else None
    s = common.settings()
    bar = tqdm(total=0, unit="scene", desc="benchmark")

    def progress(done: int, total: int, subset: str) -> None:
        bar.total = total
        bar.set_postfix_str(subset, refresh=False)
        bar.update(done - bar.n)

    try:
        with common.session(write=True, s=s) as session:
            report = common.run(
                build_benchmark,
                session,
                common.blobs(s),
                dataset,
                common.admin_user(session),
                seed=seed,
                products=slugs,
                scale=scale,
                workers=workers,
                progress=progress,
            )
    finally:
        bar.close()
    typer.echo(f"{report.scenes_written} scene(s) written ({report.candidates_rendered} candidates rendered)")
    for line in _table(report.subsets):
        typer.echo(line)


@app.command()
def status(
    dataset: Annotated[str, typer.Option(help="A benchmark dataset, generated or captured.")],
    as_json: Annotated[bool, typer.Option("--json", help="Per subset: scenes, objects, visible_brandnames.")] = False,
    scale: Annotated[float, typer.Option(help="Compare with this fraction of the paper's counts.")] = 1.0,
) -> None:
    """Scenes, objects and visible brand names per subset beside the paper's counts."""
    with common.session(write=False) as session:
        rows = common.run(benchmark_status, session, dataset, scale=scale)
    typer.echo(_json(rows) if as_json else "\n".join(_table(rows)))
