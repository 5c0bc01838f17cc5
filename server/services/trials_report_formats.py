"""Table III (:class:`server.services.trials_report.TrialsTable`) written out: aligned text in the paper's layout,
JSON (the API's ``TrialsTableOut``) and CSV.
"""

from __future__ import annotations

import csv
import io
from typing import Any

from robot.trial_record import Method, Stage
from server.schemas.trials import TrialRunOut
from server.services.trials_report import COLUMNS, CONFIDENCE, FACING_LABELS, SUBSET_LABELS, Rate, Row, TrialsTable

CELL_WIDTH = 19
LABEL_WIDTH = 14


def _cell_text(rate: Rate | None) -> str:
    if rate is None:
        return "-"
    low, high = rate.interval
    return f"{rate.rate:.2f} [{low:.2f}, {high:.2f}]"


def _run_line(method: Method, run: TrialRunOut | None) -> str:
    if run is None:
        return f"  {method.value + ':':<10}no run"
    model = f", model {run.model_id}" if run.model_id is not None else ""
    state = f"finished {run.finished_at:%Y-%m-%d %H:%M}" if run.finished_at else "not finished"
    return f"  {method.value + ':':<10}run {run.id}, seed {run.seed}{model}, {run.trials} trial(s), {state}"


def format_table(t: TrialsTable) -> str:
    """Table III as aligned plain text in the paper's layout, the runs it comes from above it, then the
    incomplete rows and the retries (apart from the rates)."""
    out = [f"Table III: placement trials on benchmark {t.benchmark!r}, {t.perception} perception"]
    out += [_run_line(m, t.runs[m]) for m in Method]
    out.append("")
    head = " " * (LABEL_WIDTH + 8)
    out.append(f"{head}{'Baseline':<{2 * CELL_WIDTH}}Active")
    titles = "".join(f"{title:<{CELL_WIDTH}}" for _, _, title in COLUMNS)
    out.append(f"{'':<{LABEL_WIDTH}}{'Trials':>6}  {titles}".rstrip())
    for row in t.rows:
        label = row.label if row.brand_facing is None else f"  {row.label}"
        cells = "" if row.group else "".join(f"{_cell_text(row.cells[(m, s)]):<{CELL_WIDTH}}" for m, s, _ in COLUMNS)
        out.append(f"{label:<{LABEL_WIDTH}}{row.objects:>6}  {cells}".rstrip())
    out.append(
        f"Rates of first attempts with their {CONFIDENCE:.0%} Wilson score intervals; '-': not attempted or no run."
    )
    # a row of a run not yet done (or stopped): its rates are over fewer trials than the benchmark's objects
    missing = [
        f"  {m.value} run {run.id}: {row.trials[m]} of {row.objects} {_full_label(row)} trial(s) stored"
        for row in t.rows
        if not row.group
        for m in Method
        if (run := t.runs[m]) is not None and 0 < row.trials[m] != row.objects
    ]
    if missing:
        out += ["", "Incomplete rows (rates over the trials stored):", *missing]
    retried = [r for r in t.retries if r.failed or r.retried]
    if retried:
        out += [
            "",
            "Retries at the end of each scene (not in the rates): failed first attempts, retried, placed by the retry",
        ]
        for r in retried:
            out.append(
                f"  {r.label:<22}{r.method.value:<10}{r.failed:>4} failed{r.retried:>5} retried{r.placed:>5} placed"
            )
    return "\n".join(out) + "\n"


def _full_label(row: Row) -> str:
    return SUBSET_LABELS[row.subset] + (f" {FACING_LABELS[row.brand_facing]}" if row.brand_facing else "")


def _key(method: Method, stage: Stage) -> str:
    return f"{method.value}_{stage.value}"


def to_json(t: TrialsTable) -> dict[str, Any]:
    """The table as JSON (the shape of ``server.schemas.trials.TrialsTableOut``)."""
    return {
        "benchmark": t.benchmark,
        "perception": t.perception,
        "model_id": t.model_id,
        "seed": t.seed,
        "confidence": CONFIDENCE,
        "runs": {m.value: (run.model_dump(mode="json") if run else None) for m, run in t.runs.items()},
        "columns": [{"method": m.value, "stage": s.value, "title": title} for m, s, title in COLUMNS],
        "rows": [
            {
                "label": row.label,
                "subset": row.subset.value,
                "brand_facing": row.brand_facing.value if row.brand_facing else None,
                "group": row.group,
                "objects": row.objects,
                "trials": {m.value: n for m, n in row.trials.items()},
                "not_attempted": {m.value: n for m, n in row.not_attempted.items()},
                "cells": {
                    m.value: {
                        s.value: (c.json() if (c := row.cells[(m, s)]) else None) for mm, s, _ in COLUMNS if mm is m
                    }
                    for m in Method
                },
            }
            for row in t.rows
        ],
        "retries": [
            {
                "label": r.label,
                "subset": r.subset.value,
                "brand_facing": r.brand_facing.value if r.brand_facing else None,
                "method": r.method.value,
                "failed": r.failed,
                "retried": r.retried,
                "placed": r.placed,
            }
            for r in t.retries
        ],
    }


def to_csv(t: TrialsTable) -> str:
    """One line per row of the table: row, subset, brand_facing, group, objects, the trials stored per method, then
    per column ``<method>_<stage>_{rate,low,high,successes,trials}`` (empty for ``-``). Retries are not in it."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    stats = ("rate", "low", "high", "successes", "trials")
    writer.writerow(
        ["row", "subset", "brand_facing", "group", "objects", *(f"{m.value}_trials" for m in Method)]
        + [f"{_key(m, s)}_{stat}" for m, s, _ in COLUMNS for stat in stats]
    )
    for row in t.rows:
        values: list[Any] = [
            row.label,
            row.subset.value,
            row.brand_facing.value if row.brand_facing else "",
            int(row.group),
            row.objects,
            *(row.trials[m] for m in Method),
        ]
        for m, s, _ in COLUMNS:
            cell = row.cells[(m, s)]
            if cell is None:
                values += [""] * len(stats)
            else:
                low, high = cell.interval
                values += [f"{cell.rate:.4f}", f"{low:.4f}", f"{high:.4f}", cell.successes, cell.trials]
        writer.writerow(values)
    return buffer.getvalue()
