"""Table III of the brand-name paper from the trials in the catalog: rates per subset (and BN-UP / BN-DOWN), each
with its 95% Wilson score interval, as aligned text, JSON or CSV; retries counted apart.

The paper's metrics (Sec. VII-B): "Pick Succ.: The picking stage is success if the robot can grasp the object
without dropping it before placing it. Place Succ.: The placement stage is success if the object is put in the
designated bin with brandname facing outward"; for active manipulation "“First Pick Succ.,” if the suction cup
stably suck the item without dropping it. The “Second Pick Succ.” follows the baseline “Pick Succ.”". Its layout:
rows Single-1, Duplicated-2, Multiple-2, then Clutter-3/5/7 each split into BN-UP and BN-DOWN; ``-`` where a
method was not attempted (the baseline on brand-down objects).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from labeling.vocabulary import BrandFacing, Subset
from robot.trial_record import Method, Stage
from server.db.models import Dataset, Scene, SceneObject, Trial, TrialRun
from server.schemas.trials import TrialRunOut
from server.services.errors import InvalidInput
from server.services.trials_store import PERCEPTIONS, benchmark_dataset
from server.services.trials_views import run_out

CONFIDENCE = 0.95
Z_95 = 1.959963984540054  # the standard normal's 97.5th percentile: a two-sided 95% interval
DEFAULT_PERCEPTION = "fcn"  # the paper's: brand names found by the FCN

UNCLUTTERED = (Subset.single_1, Subset.duplicated_2, Subset.multiple_2)
CLUTTERED = (Subset.clutter_3, Subset.clutter_5, Subset.clutter_7)
SUBSET_LABELS = {
    Subset.single_1: "Single-1",
    Subset.duplicated_2: "Duplicated-2",
    Subset.multiple_2: "Multiple-2",
    Subset.clutter_3: "Clutter-3",
    Subset.clutter_5: "Clutter-5",
    Subset.clutter_7: "Clutter-7",
}
FACING_LABELS = {BrandFacing.up: "BN-UP", BrandFacing.down: "BN-DOWN"}
COLUMNS: tuple[tuple[Method, Stage, str], ...] = (
    (Method.baseline, Stage.pick, "Pick Succ."),
    (Method.baseline, Stage.place, "Place Succ."),
    (Method.active, Stage.first_pick, "First Pick Succ."),
    (Method.active, Stage.second_pick, "Second Pick Succ."),
    (Method.active, Stage.place, "Place Succ."),
)


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial rate p̂ = successes / trials:

        centre = (p̂ + z²/2n) / (1 + z²/n),   half-width = z / (1 + z²/n) · √(p̂(1 − p̂)/n + z²/4n²)

    with n = trials and z = 1.96 for 95%. Unlike p̂ ± z√(p̂(1 − p̂)/n) it stays inside [0, 1] and does not shrink
    to nothing at 0 or n successes (0 of 10 → 0.000–0.278).
    """
    if trials <= 0 or not 0 <= successes <= trials:
        raise ValueError(f"successes: 0 to trials (> 0), got {successes} of {trials}")
    p = successes / trials
    z2 = z * z
    denominator = 1 + z2 / trials
    centre = (p + z2 / (2 * trials)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials))
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class Rate:
    """``successes`` of ``trials`` first attempts."""

    successes: int
    trials: int

    @property
    def rate(self) -> float:
        return self.successes / self.trials

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.trials)

    def json(self) -> dict[str, Any]:
        low, high = self.interval
        return {"successes": self.successes, "trials": self.trials, "rate": self.rate, "low": low, "high": high}


@dataclass(frozen=True)
class Row:
    """One row of Table III. ``brand_facing`` None: the whole subset; ``group``: a Clutter-N row above its
    BN-UP / BN-DOWN rows, with counts only. ``objects``: the benchmark's objects in the row (the paper's Trials);
    ``trials`` / ``not_attempted`` per method: first attempts stored, and those the method could not try;
    ``cells`` per column of :data:`COLUMNS`: a rate, or None for the paper's ``-``."""

    label: str
    subset: Subset
    brand_facing: BrandFacing | None
    group: bool
    objects: int
    trials: Mapping[Method, int]
    not_attempted: Mapping[Method, int]
    cells: Mapping[tuple[Method, Stage], Rate | None]


@dataclass(frozen=True)
class RetryCount:
    """A row's failed first attempts (tried, not placed), how many were retried, and how many a retry placed;
    ``label`` names the row in full ("Clutter-3 BN-UP")."""

    label: str
    subset: Subset
    brand_facing: BrandFacing | None
    method: Method
    failed: int
    retried: int
    placed: int


@dataclass(frozen=True)
class TrialsTable:
    benchmark: str
    perception: str
    model_id: int | None
    seed: int | None
    runs: Mapping[Method, TrialRunOut | None]
    rows: Sequence[Row]
    retries: Sequence[RetryCount]


@dataclass(frozen=True)
class _Done:
    """What the table needs of one stored trial."""

    subset: Subset
    brand_facing: BrandFacing
    retry: bool
    attempted: bool
    outcomes: Mapping[str, bool | None]
    succeeded: bool


def default_perception(session: Session, benchmark: str) -> str:
    """The perception of ``benchmark``'s newest run, or the paper's (FCN) when it has none."""
    dataset = benchmark_dataset(session, benchmark)
    newest = session.scalar(
        select(TrialRun.perception)
        .where(TrialRun.dataset_id == dataset.id)
        .order_by(TrialRun.created_at.desc(), TrialRun.id.desc())
        .limit(1)
    )
    return newest or DEFAULT_PERCEPTION


def is_real(run: TrialRun) -> bool:
    """Whether ``run`` ran on a real cell (its stored cell says so), not in the simulation."""
    return bool((run.cell or {}).get("real", False))


def _newest_run(
    session: Session,
    dataset: Dataset,
    method: Method,
    perception: str,
    model_id: int | None,
    seed: int | None,
    real: bool = False,
) -> TrialRunOut | None:
    stmt = select(TrialRun).where(
        TrialRun.dataset_id == dataset.id, TrialRun.method == method, TrialRun.perception == perception
    )
    if model_id is not None:
        stmt = stmt.where(TrialRun.model_id == model_id)
    if seed is not None:
        stmt = stmt.where(TrialRun.seed == seed)
    # a real cell's runs and the simulation's never share a table (the cell is JSON: chosen here, not in SQL)
    candidates = session.scalars(stmt.order_by(TrialRun.created_at.desc(), TrialRun.id.desc()))
    run = next((r for r in candidates if is_real(r) == real), None)
    if run is None:
        return None
    count = session.scalar(select(func.count(Trial.id)).where(Trial.run_id == run.id)) or 0
    return run_out(run, dataset.name, count)


def _stored(session: Session, run_id: int) -> list[_Done]:
    columns = (Trial.subset, Trial.brand_facing, Trial.retry, Trial.attempted, Trial.outcomes, Trial.succeeded)
    return [_Done(*row) for row in session.execute(select(*columns).where(Trial.run_id == run_id))]


def _in_row(done: _Done, subset: Subset, facing: BrandFacing | None) -> bool:
    return done.subset is subset and (facing is None or done.brand_facing is facing)


def _cells(method: Method, first: Sequence[_Done], has_run: bool) -> dict[tuple[Method, Stage], Rate | None]:
    """A rate per stage of ``method`` over the row's first attempts ``first``: successes / all of them (an
    object the method could not try counts as a failure); None (``-``) when no run exists, the row has no
    trial, or the method tried none of them."""
    cells: dict[tuple[Method, Stage], Rate | None] = {}
    scored = has_run and bool(first) and any(d.attempted for d in first)
    for m, stage, _ in COLUMNS:
        if m is method:
            ok = sum(1 for d in first if d.outcomes.get(stage.value) is True)
            cells[(m, stage)] = Rate(ok, len(first)) if scored else None
    return cells


def _leaves() -> list[tuple[Subset, BrandFacing | None]]:
    leaves: list[tuple[Subset, BrandFacing | None]] = [(s, None) for s in UNCLUTTERED]
    for subset in CLUTTERED:
        leaves += [(subset, BrandFacing.up), (subset, BrandFacing.down)]
    return leaves


def trials_table(
    session: Session,
    benchmark: str,
    *,
    perception: str,
    model_id: int | None = None,
    seed: int | None = None,
    real: bool = False,
) -> TrialsTable:
    """Table III of benchmark dataset ``benchmark`` from the newest run per method with ``perception`` (and
    ``model_id``, ``seed`` when given) in the simulated cell, or on a real cell with ``real``. A rate counts first
    attempts only (``retry`` False): successes / the row's trials; the retries of failed items are counted in
    :attr:`TrialsTable.retries`, not in the rates."""
    if perception not in PERCEPTIONS:
        raise InvalidInput("perception", f"one of {', '.join(PERCEPTIONS)}, got {perception!r}")
    dataset = benchmark_dataset(session, benchmark)
    objects: dict[tuple[Subset, BrandFacing | None], int] = {}
    counted = session.execute(
        select(Scene.subset, SceneObject.brand_facing, func.count(SceneObject.id))
        .join(Scene, Scene.id == SceneObject.scene_id)
        .where(Scene.dataset_id == dataset.id, Scene.subset.is_not(None))
        .group_by(Scene.subset, SceneObject.brand_facing)
    )
    for subset, facing, n in counted:
        if subset is None:
            continue
        objects[(subset, None)] = objects.get((subset, None), 0) + n
        if facing is not None:
            objects[(subset, facing)] = objects.get((subset, facing), 0) + n
    runs = {m: _newest_run(session, dataset, m, perception, model_id, seed, real) for m in Method}
    stored = {m: _stored(session, run.id) if run else [] for m, run in runs.items()}
    leaves: dict[tuple[Subset, BrandFacing | None], Row] = {}
    retries: list[RetryCount] = []
    for subset, facing in _leaves():
        label = SUBSET_LABELS[subset] if facing is None else FACING_LABELS[facing]
        trials: dict[Method, int] = {}
        not_attempted: dict[Method, int] = {}
        cells: dict[tuple[Method, Stage], Rate | None] = {}
        for method in Method:
            row = [d for d in stored[method] if _in_row(d, subset, facing)]
            first = [d for d in row if not d.retry]
            again = [d for d in row if d.retry]
            trials[method] = len(first)
            not_attempted[method] = sum(1 for d in first if not d.attempted)
            cells |= _cells(method, first, runs[method] is not None)
            if runs[method] is not None and (first or again):
                failed = sum(1 for d in first if d.attempted and not d.succeeded)
                placed = sum(1 for d in again if d.succeeded)
                name = SUBSET_LABELS[subset] + (f" {label}" if facing else "")
                tried = sum(1 for d in again if d.attempted)  # a real cell's operator may decline a retry
                retries.append(RetryCount(name, subset, facing, method, failed, tried, placed))
        leaves[(subset, facing)] = Row(
            label, subset, facing, False, objects.get((subset, facing), 0), trials, not_attempted, cells
        )
    rows: list[Row] = [leaves[(s, None)] for s in UNCLUTTERED]
    for subset in CLUTTERED:
        parts = [leaves[(subset, BrandFacing.up)], leaves[(subset, BrandFacing.down)]]
        total = {m: sum(p.trials[m] for p in parts) for m in Method}
        skipped = {m: sum(p.not_attempted[m] for p in parts) for m in Method}
        empty = {(m, s): None for m, s, _ in COLUMNS}
        rows.append(
            Row(SUBSET_LABELS[subset], subset, None, True, objects.get((subset, None), 0), total, skipped, empty)
        )
        rows += parts
    return TrialsTable(dataset.name, perception, model_id, seed, runs, rows, retries)
