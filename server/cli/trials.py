"""``textpnp trials``: the placement trials of the brand-name paper on a benchmark dataset (issue 19).

Commands: ``report`` prints Table III from the trials in the catalog. (``run`` and ``task``, the runner's commands,
belong here too; each command is one function below that parses its options and calls a service.)
"""

from __future__ import annotations

import enum
import json
import logging
from pathlib import Path
from typing import Annotated

import typer

from server.blobs import atomic_write
from server.cli import common
from server.services.trials_report import default_perception, format_table, to_csv, to_json, trials_table

log = logging.getLogger(__name__)

app = typer.Typer(help="Placement trials on a benchmark: Table III of the brand-name paper.", no_args_is_help=True)


class Perception(enum.StrEnum):
    """How the trials found the brand names: the scene's ground truth, or the trained FCN."""

    truth = "truth"
    fcn = "fcn"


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
) -> None:
    """Table III: per subset (Clutter-N split into BN-UP and BN-DOWN) the baseline's Pick / Place and the active
    method's First Pick / Second Pick / Place success of first attempts, each with its 95% Wilson interval, from
    the newest matching run of each method; retries are counted apart."""
    common.checked_name(benchmark, "--benchmark")
    if seed is not None and seed < 0:
        raise common.fail(f"--seed: a seed ≥ 0, got {seed}")
    with common.session(write=False) as session:
        chosen = perception.value if perception else common.run(default_perception, session, benchmark)
        table = common.run(trials_table, session, benchmark, perception=chosen, model_id=model_id, seed=seed)
    if output_format is ReportFormat.json:
        text = json.dumps(to_json(table), indent=2) + "\n"
    elif output_format is ReportFormat.csv:
        text = to_csv(table)
    else:
        text = format_table(table)
    if out is None:
        typer.echo(text, nl=False)
        return
    try:
        atomic_write(out, text.encode(), durable=False)
    except OSError as exc:
        raise common.fail(f"--out: cannot write {out}: {exc.strerror}") from None
    log.info("Table III of %s written to %s", benchmark, out)
