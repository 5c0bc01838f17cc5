"""``textpnp trials``: the placement trials of the brand-name paper on a benchmark dataset (issue 19).

Commands: ``run`` runs (or continues) the trials of a method on a benchmark in the simulated cell, ``report`` prints
Table III from the trials in the catalog, ``task`` carries out an APC-style work order. Each command is one function
below that parses its options and calls a service.
"""

from __future__ import annotations

import enum
import json
import logging
import time
from pathlib import Path
from typing import Annotated, Any

import typer

from robot.trial_record import Method
from server.blobs import atomic_write
from server.cli import common
from server.services.errors import ServiceError
from server.services.trials_report import default_perception, trials_table
from server.services.trials_report_formats import format_table, to_csv, to_json

log = logging.getLogger(__name__)

app = typer.Typer(help="Placement trials on a benchmark: Table III of the brand-name paper.", no_args_is_help=True)


class Perception(enum.StrEnum):
    """How the trials found the brand names: the scene's ground truth, or the trained FCN."""

    truth = "truth"
    fcn = "fcn"


class Confirm(enum.StrEnum):
    """Where a real cell's operator answers: at the prompt, or on the trials page."""

    prompt = "prompt"
    browser = "browser"


class ReportFormat(enum.StrEnum):
    table = "table"
    json = "json"
    csv = "csv"


# --- report --------------------------------------------------------------------------------------------------------


@app.command()
def report(
    benchmark: Annotated[str, typer.Option(help="The benchmark dataset the trials ran on.")],
    perception: Annotated[
        Perception | None, typer.Option(help="Runs of this perception (default: that of the newest run).")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Runs of this seed (default: the newest run per method).")] = None,
    model_id: Annotated[int | None, typer.Option("--model-id", help="Runs with this brand-name model.")] = None,
    output_format: Annotated[
        ReportFormat, typer.Option("--format", help="table: aligned like the paper; json; csv.")
    ] = ReportFormat.table,
    out: Annotated[Path | None, typer.Option(help="Write to this file instead of printing.")] = None,
    real: Annotated[bool, typer.Option("--real", help="Runs on a real cell (default: the simulated cell's).")] = False,
) -> None:
    """Table III: per subset (Clutter-N split into BN-UP and BN-DOWN) the baseline's Pick / Place and the active
    method's First Pick / Second Pick / Place success of first attempts, each with its 95% Wilson interval, from
    the newest matching run of each method; retries are counted apart."""
    common.checked_name(benchmark, "--benchmark")
    if seed is not None and seed < 0:
        raise common.fail(f"--seed: a seed ≥ 0, got {seed}")
    with common.session(write=False) as session:
        chosen = perception.value if perception else common.run(default_perception, session, benchmark)
        table = common.run(trials_table, session, benchmark, perception=chosen, model_id=model_id, seed=seed, real=real)
    if not any(table.runs.values()):
        wanted = ", ".join(
            f"{name} {value}" for name, value in (("model", model_id), ("seed", seed)) if value is not None
        )
        where = " on a real cell" if real else ""
        raise common.fail(
            f"no trial run of {benchmark} with {chosen} perception{f' ({wanted})' if wanted else ''}{where}: "
            "`textpnp trials run` makes one"
        )
    seeds = {m.value: r.seed for m, r in table.runs.items() if r is not None}
    if len(set(seeds.values())) > 1:
        each = ", ".join(f"{method} seed {value}" for method, value in seeds.items())
        typer.echo(f"warning: the newest runs differ in seed ({each}): pass --seed S to compare one seed", err=True)
    if output_format is ReportFormat.json:
        text = json.dumps(to_json(table), indent=2) + "\n"
    elif output_format is ReportFormat.csv:
        text = to_csv(table)
    else:
        text = format_table(table)
    if out is None:
        typer.echo(text, nl=False)
        return
    if not out.parent.is_dir():  # as `trials task --out` and `capture --out`: a mistyped folder is not made
        raise common.fail(f"--out: the folder {out.parent} does not exist")
    try:
        atomic_write(out, text.encode(), durable=False)
    except OSError as exc:
        raise common.fail(f"--out: cannot write {out}: {exc.strerror}") from None
    log.info("Table III of %s written to %s", benchmark, out)


# --- run -------------------------------------------------------------------------------------------------------------


def _subsets(values: list[str]) -> tuple[Any, ...]:
    from labeling.vocabulary import Subset

    out = []
    for value in values:
        try:
            out.append(Subset(value.lower()))
        except ValueError:
            known = ", ".join(s.value for s in Subset)
            raise common.fail(f"--subset: {value!r} is not a subset ({known})") from None
    return tuple(out)


@app.command()
def run(
    benchmark: Annotated[str, typer.Option(help="The benchmark dataset (`textpnp benchmark build`).")],
    method: Annotated[Method, typer.Option(help="baseline: the UR5 alone; active: the UR3's suction first.")],
    subset: Annotated[list[str], typer.Option(help="Only these subsets (repeatable), e.g. clutter-7.")] = [],  # noqa: B006
    perception: Annotated[Perception, typer.Option(help="truth: the scene's own labels; fcn: the trained nets.")] = (
        Perception.truth
    ),
    model: Annotated[int | None, typer.Option(help="The brand-name model's id (with --perception fcn).")] = None,
    object_model: Annotated[
        int | None, typer.Option(help="The object model's id (fcn, active: the first pick's masks).")
    ] = None,
    seed: Annotated[int, typer.Option(help="The run's seed: same seed, same table.")] = 0,
    workers: Annotated[int, typer.Option(help="Simulation processes (one cell each).")] = 1,
    scheduler: Annotated[
        str | None, typer.Option(help="Run the trials on a Dask cluster, e.g. tcp://host:8786.")
    ] = None,
    keyframes: Annotated[bool, typer.Option(help="Render the key frames of every trial.")] = True,
    retry: Annotated[bool, typer.Option(help="Retry failed items in the tote once, at the scene's end.")] = True,
    cell: Annotated[
        Path | None,
        typer.Option(help="A real cell's description file (both arms ur-rtde://HOST): run the trials on it."),
    ] = None,
    confirm: Annotated[
        Confirm, typer.Option(help="Real cell: the operator answers at this prompt or on the trials page.")
    ] = Confirm.prompt,
) -> None:
    """Run the placement trials of a method on every object of a benchmark (one trial each), storing each as it
    ends; a re-run continues the run and never repeats a finished trial. In the simulated cell by default; with
    --cell on the real cell it describes, the operator laying out each scene and confirming each place at the
    prompt."""
    from tqdm import tqdm

    from server.services.trials_run import TrialsRequest, run_trials

    common.checked_name(benchmark, "--benchmark")
    if workers > 1 and scheduler:
        raise common.fail("--workers, --scheduler: choose one (the cluster has its own workers)")
    request = TrialsRequest(
        benchmark,
        method,
        _subsets(subset),
        perception.value,
        model,
        object_model,
        seed,
        workers,
        keyframes,
        retry,
    )
    if cell is not None:
        _run_real(request, cell, scheduler, confirm)
        return
    s = common.settings()
    common.upgrade(s)
    db = common.database(s)
    bar = tqdm(unit="trial", desc=f"trials {method.value}")

    def progress(done: int, total: int, what: str) -> None:
        bar.total = total
        bar.update(done - bar.n)
        bar.set_postfix_str(what)
        log.info(what)

    client = common.dask_client(scheduler)
    try:
        with db.read_session() as session:
            user = common.admin_user(session)
        executor = client.get_executor() if client is not None else None
        try:
            report = run_trials(db, common.blobs(s), request, user, progress, executor)
        except ServiceError as exc:
            bar.close()  # the bar's line ends before the error is printed on its own
            raise common.fail(exc.message) from None
    except KeyboardInterrupt:
        bar.close()
        raise common.fail(
            "interrupted: every finished trial is stored; run the same command again to continue"
        ) from None
    finally:
        bar.close()
        db.dispose()
        if client is not None:
            client.close()
    typer.echo(
        f"run {report.run_id}: {report.ran} trial(s) run, {report.skipped} already done, {report.retried} retried; "
        f"{report.placed} placed; {report.seconds:.1f} s"
    )


def _run_real(request: Any, cell: Path, scheduler: str | None, confirm: Confirm) -> None:
    """``trials run --cell FILE``: the trials on the real cell, one at a time, the operator at this prompt or in the
    browser."""
    from capture.hardware import ArmError, FrameDropped
    from robot.hardware import BackendUnavailable, ToolError
    from robot.operator import Operator, OperatorStopped, PromptOperator
    from robot.real_arm import CellFault
    from server.cli.robot import cell_description
    from server.services.operator_questions import BrowserOperator
    from server.services.trials_real import open_hardware, prepare_real_run, real_arms, run_real_trials

    description = cell_description(cell)
    if not real_arms(description):
        raise common.fail("--cell: its arms are simulated (backend 'sim'); simulated trials run without --cell")
    if scheduler or request.workers > 1:
        raise common.fail("--cell: a real cell runs one trial at a time (no --workers, no --scheduler)")
    if request.perception != "fcn":
        raise common.fail("--perception: a real camera has no ground truth; use fcn with --model")
    s = common.settings()
    common.upgrade(s)
    db = common.database(s)

    def progress(done: int, total: int, what: str) -> None:
        typer.echo(f"[{done}/{total}] {what}")

    try:
        with db.read_session() as session:
            user = common.admin_user(session)
        perceiver_for = prepare_real_run(db, common.blobs(s), request, description)  # refused before anything moves
        with open_hardware(description) as hardware:
            operator: Operator = (
                PromptOperator(input, typer.echo) if confirm is Confirm.prompt else BrowserOperator(db, tell=typer.echo)
            )
            report = run_real_trials(
                db, common.blobs(s), request, user, description, hardware, operator, perceiver_for, progress
            )
    except ServiceError as exc:
        raise common.fail(exc.message) from None
    except BackendUnavailable as exc:
        raise common.fail(f"--cell: {exc}") from None
    except (OperatorStopped, KeyboardInterrupt, ArmError, ToolError, CellFault, FrameDropped) as exc:
        why = str(exc) or "interrupted"
        raise common.fail(
            f"stopped ({why}): every finished trial is stored; run the same command to continue"
        ) from None
    finally:
        db.dispose()
    typer.echo(
        f"run {report.run_id}: {report.ran} trial(s) run, {report.skipped} already done, {report.retried} retried; "
        f"{report.placed} placed; {report.seconds:.1f} s"
    )


# --- task ------------------------------------------------------------------------------------------------------------


@app.command()
def task(
    file: Annotated[Path, typer.Argument(help="The work order (JSON): a benchmark scene and items with target bins.")],
    out: Annotated[Path, typer.Option(help="Where to write the item-location report (JSON).")],
    method: Annotated[Method, typer.Option(help="baseline or active.")] = Method.active,
    perception: Annotated[Perception, typer.Option(help="truth or fcn.")] = Perception.truth,
    model: Annotated[int | None, typer.Option(help="The brand-name model's id (fcn).")] = None,
    object_model: Annotated[int | None, typer.Option(help="The object model's id (fcn, active).")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the cell's randomness.")] = 0,
) -> None:
    """Carry out an APC-style work order in the simulated cell, item after item on one scene, and write where every
    item ended (the item-location report)."""
    from tqdm import tqdm

    from robot.task_file import write_report
    from server.services.trials_task import run_task

    if not file.is_file():
        raise common.fail(f"FILE: {file} is not a file")
    if not out.parent.is_dir():
        raise common.fail(f"--out: the folder {out.parent} does not exist")
    s = common.settings()
    common.upgrade(s)
    db = common.database(s)
    bar = tqdm(unit="item", desc="task")
    start = time.perf_counter()

    def progress(done: int, total: int, what: str) -> None:
        bar.total = total
        bar.update(done - bar.n)
        log.info(what)

    try:
        result = common.run(
            run_task,
            db,
            common.blobs(s),
            file,
            method,
            perception=perception.value,
            model_id=model,
            object_model_id=object_model,
            seed=seed,
            progress=progress,
        )
    finally:
        bar.close()
        db.dispose()
    try:
        write_report(out, result.report)
    except OSError as exc:
        raise common.fail(f"--out: cannot write {out}: {exc.strerror}") from None
    placed = sum(r.succeeded for r in result.records)
    typer.echo(
        f"{placed} of {len(result.records)} item(s) placed in their bins; report in {out} "
        f"({time.perf_counter() - start:.1f} s)"
    )
