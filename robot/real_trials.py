"""Placement trials on the real cell, scene by scene: the operator lays out a benchmark scene, its objects are tried
top-most first (by the heights the benchmark stores), then the failed items the operator still sees in the tote
are retried once each (NimbRo's APC system: "Failed objects are retried at the end of the picking sequence"). Each
trial runs the method's state machine over :class:`robot.real_placement.RealPlacementCell` — the simulated trial's
code on the real hardware — and its outcomes come from the tools' signals and the operator
(:mod:`robot.trial_outcomes`). A brand-down object is not attempted by the baseline, as in the simulation.

Units: millimetres, seconds (wall clock); poses in the cell's world frame.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import replace

from robot.cell_scene import CellObject
from robot.cell_spec import CellDescription
from robot.grasps import ProductGeometry
from robot.operator import InTote, LayOut, Operator, OperatorStopped, PlaceQuestion
from robot.perception import Perceiver
from robot.placement_fsm import Limits, TrialContext, run_machine
from robot.real_cell import CellCameras, Laid, RealCell
from robot.real_placement import RealPlacementCell
from robot.shelf_bins import BinContents
from robot.sim_trial_run import TrialSpec, attempted_record, not_attempted
from robot.trial_outcomes import stage_outcomes
from robot.trial_record import Method, Stage, TrialRecord

log = logging.getLogger(__name__)

PerceiverFor = Callable[[Mapping[int, str]], Perceiver]  # the scene's products by instance → the perceiver


class StoppedAfter(OperatorStopped):
    """The run stops after a trial that was made — at its place question (its place unconfirmed), or while the
    cell was tidied after it: the trial (``record``) is to be stored, it is not run again, and then the run stops."""

    def __init__(self, record: TrialRecord, why: str) -> None:
        super().__init__(why)
        self.record = record


def run_real_trial(
    cell: RealCell,
    cameras: CellCameras,
    perceiver: Perceiver,
    spec: TrialSpec,
    description: CellDescription,
    catalog: Mapping[str, ProductGeometry],
    operator: Operator,
    *,
    keyframes: bool = True,
    limits: Limits | None = None,
    bins: BinContents | None = None,
) -> TrialRecord:
    """Run ``spec`` on the scene as the cell holds it now: the record, pick outcomes from the tools' signals, the
    place from the operator's answer; ``bins``: what the run has put in the shelf's bins (None: they are empty).
    An interruption (Ctrl-C, :class:`robot.real_arm.CellFault`, no camera frame) stops both arms and propagates,
    the trial unjudged; the operator stopping at the place question raises :class:`StoppedAfter` with the trial's
    record."""
    started = time.perf_counter()
    t0 = cell.time_s
    slug = cell.products[spec.instance].slug
    question = PlaceQuestion(spec.scene, spec.instance, slug, spec.bin_name, spec.retry)
    real = RealPlacementCell(cell, cameras, perceiver, catalog, description, question, operator, keyframes, bins)
    ctx = TrialContext(real, spec.method, limits or Limits())
    seconds: dict[str, float] = {}
    unconfirmed: OperatorStopped | None = None
    try:
        transitions = run_machine(ctx, seconds)
    except OperatorStopped as stopped:
        if real.confirmed is not None or "place" not in ctx.entered:
            cell.stop()
            raise
        # the trial was made, only its place not confirmed: stored so, never run again, and the run stops
        cell.stop()
        transitions, unconfirmed = [], stopped
    except BaseException:
        # interrupted (Ctrl-C, a controller fault, a camera that gives no frame): nothing moves on, nothing is
        # judged; the operator sees to the cell and the re-run continues
        cell.stop()
        raise
    finally:
        cameras.T_world_cam = cameras.views[0][1].copy()  # the next item is looked for in the tote again
    confirmed = bool(real.confirmed)
    outcomes = stage_outcomes(spec.method, ctx.entered, real.evidence, confirmed)
    judged = None if real.confirmed is None or confirmed else "the operator saw it elsewhere or brand in"
    if unconfirmed is not None:
        judged = f"place: not confirmed ({unconfirmed})"
    seconds["total"] = time.perf_counter() - started
    record = attempted_record(
        spec,
        slug,
        ctx,
        real.evidence,
        transitions,
        (t0, cell.time_s),
        seconds,
        outcomes,
        final_T_world_obj=None,  # a real cell does not track its objects
        final_place=spec.bin_name if outcomes[Stage.place] else None,
        judged=judged,
    )
    if unconfirmed is not None:
        raise StoppedAfter(record, str(unconfirmed))
    try:
        real.tidy()
    except BaseException as e:
        # the trial was made and is judged: stored, then the run stops (an arm that cannot go home, a fault)
        cell.stop()
        raise StoppedAfter(record, f"after the trial: {e}") from e
    return record


def run_real_scene(
    cell: RealCell,
    cameras: CellCameras,
    objects: Sequence[CellObject],
    specs: Sequence[TrialSpec],
    description: CellDescription,
    perceiver_for: PerceiverFor,
    catalog: Mapping[str, ProductGeometry],
    operator: Operator,
    *,
    done: Mapping[tuple[int, bool], bool] | None = None,
    retry: bool = True,
    keyframes: bool = True,
    limits: Limits | None = None,
) -> Iterator[TrialRecord]:
    """Clear one scene on the real cell: the operator lays it out (every object, as the benchmark stores the
    scene: a brand-down object the baseline does not try is still part of the clutter), ``specs`` (one first
    attempt per object) are tried top-most first, then the failed ones the operator still sees in the tote are
    retried; each record is yielded as its trial ends (store it then: a real trial is not replayed).

    ``done``: the trials already stored, (instance, retry) → placed (a resumed run): the operator lays out the scene
    less what those placed, only the missing trials run, and a failed first attempt without a retry is retried."""
    done = dict(done or {})
    by_instance = {s.instance: s for s in specs}
    if len(by_instance) != len(specs) or any(s.retry for s in specs):
        raise ValueError("specs: one first attempt per object expected")
    slugs = {o.instance: o.product.slug for o in objects}
    for spec in specs:
        if spec.instance not in slugs:
            raise ValueError(f"specs: no object {spec.instance} in scene {spec.scene!r}")

    def untried(spec: TrialSpec) -> bool:
        return spec.method is Method.baseline and spec.brand_facing == "down"

    todo = [s for s in specs if (s.instance, False) not in done and not untried(s)]
    height = {o.instance: float(o.T_world_obj[2, 3]) for o in objects}
    todo.sort(key=lambda s: (-round(height[s.instance], 1), s.instance))
    failed = [i for (i, again), placed in sorted(done.items()) if not again and not placed and (i, True) not in done]
    failed = [i for i in failed if not untried(by_instance[i])]
    for spec in specs:
        if untried(spec) and (spec.instance, False) not in done:
            yield not_attempted(spec, slugs[spec.instance])
    if not todo and not (retry and failed):
        return
    scene = specs[0].scene
    placed_before = {i for (i, _), placed in done.items() if placed}
    left = [o for o in objects if o.instance not in placed_before]
    operator.lay_out(LayOut(scene, tuple((o.instance, o.product.slug) for o in left)))
    cell.lay_out({o.instance: Laid(o.product.slug, o.T_world_obj.copy()) for o in left})
    perceiver = perceiver_for(slugs)
    # what this call puts in the bins (a resumed run does not know where the objects placed before it lie)
    bins = BinContents()

    def trial(spec: TrialSpec) -> Iterator[TrialRecord]:
        try:
            record = run_real_trial(
                cell,
                cameras,
                perceiver,
                spec,
                description,
                catalog,
                operator,
                keyframes=keyframes,
                limits=limits,
                bins=bins,
            )
        except StoppedAfter as stopped:
            yield stopped.record  # stored, then the run stops
            raise OperatorStopped(str(stopped)) from stopped
        yield record

    for spec in todo:
        for record in trial(spec):
            if not record.succeeded:
                failed.append(spec.instance)
            yield record
    if retry:
        for instance in failed:
            again = replace(by_instance[instance], retry=True)
            if operator.still_in_tote(InTote(scene, instance, slugs[instance])):
                yield from trial(again)
            else:  # stored as such: a re-run does not ask again
                declined = not_attempted(again, slugs[instance])
                yield replace(declined, failure="not retried: the operator saw it no longer in the tote")
