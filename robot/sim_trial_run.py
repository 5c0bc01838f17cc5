"""Placement trials in the simulated cell, from a stored scene to :class:`robot.trial_record.TrialRecord` objects.

A benchmark scene is cleared as a tote is: it is loaded at its stored poses and settled, then its objects are tried
one after another, the top-most untried object next (the one a person would take first), each trial starting
where the previous left the tote; then the items that failed and still lie in the tote are retried, once each, in
the same state (NimbRo's APC system: "Failed objects are retried at the end of the picking sequence"). Each trial
runs the method's state machine on the simulated cell (:mod:`robot.sim_placement`), and every outcome is read from
the evidence: the hold monitors of each pick stage and the place rule on the settled pose. A trial of a brand-down
object by the baseline is not attempted (the paper: "The baseline solution is not able to deal with BN-DOWN cases
with a single arm and gripper"), and is recorded so. The cell is reseeded per scene, so a scene replays the same.

Units: millimetres, seconds; poses in the cell's world frame.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from robot.cell_scene import CellObject, load_scene
from robot.cell_spec import CellDescription
from robot.chain_cell import Evidence
from robot.grasps import ProductGeometry
from robot.perception import Perceiver
from robot.place_check import judge_place
from robot.placement_fsm import Limits, TrialContext, run_machine
from robot.shelf_bins import BinContents
from robot.sim_camera import CellCamera
from robot.sim_cell import SimCell
from robot.sim_evidence import Keyframer
from robot.sim_placement import SimPlacementCell
from robot.trial_outcomes import failure, lost, stage_outcomes
from robot.trial_record import STAGES, Method, Stage, Transition, TrialRecord

log = logging.getLogger(__name__)

PerceiverFactory = Callable[[CellCamera, Mapping[int, str]], Perceiver]


@dataclass(frozen=True)
class TrialSpec:
    """Which trial: ``method`` on object ``instance`` of ``scene`` (of ``subset``; its brand name ``brand_facing``
    as stored), to bin ``bin_name``; ``seed`` for anything random; ``retry`` for the end-of-run retry."""

    method: Method
    scene: str
    subset: str
    instance: int
    brand_facing: str
    bin_name: str
    seed: int
    perception: str
    retry: bool = False


def not_attempted(spec: TrialSpec, slug: str) -> TrialRecord:
    """The record of a trial the method cannot try (the paper's ``-``)."""
    return _record(
        spec,
        slug,
        attempted=False,
        outcomes={s: None for s in STAGES[spec.method]},
        failure="the baseline cannot pick a brand-down object",
    )


def _record(spec: TrialSpec, slug: str, **fields: Any) -> TrialRecord:
    """A record keyed as ``spec`` (its method, scene, object, subset, bin, seed, perception, retry) with
    ``fields``; the object's instance is the trial's key, even where the tool took another copy of the product."""
    return TrialRecord(
        spec.method,
        spec.scene,
        spec.instance,
        slug,
        spec.subset,
        spec.brand_facing,
        spec.bin_name,
        spec.seed,
        spec.perception,
        retry=spec.retry,
        **fields,
    )


def attempted_record(
    spec: TrialSpec,
    slug: str,
    ctx: TrialContext,
    evidence: Evidence,
    transitions: Sequence[Transition],
    clock_s: tuple[float, float],
    seconds: Mapping[str, float],
    outcomes: Mapping[Stage, bool | None],
    *,
    final_T_world_obj: list[list[float]] | None,
    final_place: str | None,
    judged: str | None,
) -> TrialRecord:
    """The record of a trial the machine ran (simulated or real): its transitions and the cell's seconds
    (``clock_s``: the cell's clock at its start and end) from the trial's start, the evidence's traces and key
    frames, and — where it was not placed — why, the place judge's words (``judged``) beside the machine's."""
    t0, t_end = clock_s
    placed = bool(outcomes[Stage.place])
    return _record(
        spec,
        slug,
        attempted=True,
        outcomes=outcomes,
        transitions=[replace(t, t_s=max(0.0, round(t.t_s - t0, 4))) for t in transitions],
        traces=evidence.traces_json(),
        seconds={k: round(v, 4) for k, v in seconds.items()},
        sim_seconds=round(t_end - t0, 3),  # the cell's own clock: simulated, or wall seconds on a real cell
        final_T_world_obj=final_T_world_obj,
        final_place=final_place,
        failure=None if placed else failure(ctx.failure, judged, lost(evidence, ctx.entered, t0)),
        keyframes=dict(evidence.keyframes),
    )


def run_trial(
    cell: SimCell,
    objects: Sequence[CellObject],
    spec: TrialSpec,
    description: CellDescription,
    perceiver_for: PerceiverFactory,
    catalog: Mapping[str, ProductGeometry],
    *,
    keyframer: Keyframer | None = None,
    limits: Limits | None = None,
) -> TrialRecord:
    """Run ``spec`` on ``objects`` (the scene, loaded afresh at its stored poses) in ``cell``: the record, outcomes
    from the physics."""
    target = next((o for o in objects if o.instance == spec.instance), None)
    if target is None:
        raise ValueError(f"instance: no object {spec.instance} in scene {spec.scene!r}")
    if spec.method is Method.baseline and spec.brand_facing == "down":
        return not_attempted(spec, target.product.slug)
    started = time.perf_counter()
    camera = load_scene(cell, objects, np.random.default_rng([spec.seed, spec.instance, int(spec.retry)]))
    try:
        slugs = {o.instance: o.product.slug for o in objects}
        return run_loaded(
            cell, camera, perceiver_for(camera, slugs), spec, description, catalog, keyframer, limits, started
        )
    finally:
        camera.close()


def brand_facing_now(cell: SimCell, instance: int, product: ProductGeometry) -> str:
    """ "up" where the object's brand-name face points above the horizon now, else "down"."""
    return "up" if float((cell.object_poses()[instance] @ product.obj_to_brand())[2, 2]) > 0 else "down"


def run_loaded(
    cell: SimCell,
    camera: CellCamera,
    perceiver: Perceiver,
    spec: TrialSpec,
    description: CellDescription,
    catalog: Mapping[str, ProductGeometry],
    keyframer: Keyframer | None = None,
    limits: Limits | None = None,
    started: float | None = None,
    bins: BinContents | None = None,
) -> TrialRecord:
    """Run ``spec`` on the scene as ``cell`` holds it now (a task runs its items one after another this way);
    ``bins``: what the run has put in the shelf's bins so far (None: they are empty), added to."""
    started = time.perf_counter() if started is None else started
    t0 = cell.time_s
    slug = cell.products[spec.instance].slug
    cell.clear_watches()
    sim = SimPlacementCell(
        cell, camera, perceiver, catalog, description, spec.instance, spec.bin_name, keyframer, bins=bins
    )
    ctx = TrialContext(sim, spec.method, limits or Limits())
    seconds: dict[str, float] = {"load": time.perf_counter() - started}
    transitions = run_machine(ctx, seconds)
    sim.tidy()
    T_final = cell.object_poses()[sim.instance]
    verdict = sim.verdict or judge_place(T_final, catalog[slug], description, spec.bin_name)
    outcomes = stage_outcomes(spec.method, ctx.entered, sim.evidence, verdict.success)
    seconds["total"] = time.perf_counter() - started
    camera.T_world_cam = sim.fixed_T_world_cam.copy()  # the next item is looked for in the tote again
    return attempted_record(
        spec,
        slug,
        ctx,
        sim.evidence,
        transitions,
        (t0, cell.time_s),
        seconds,
        outcomes,
        final_T_world_obj=T_final.tolist(),
        final_place=verdict.where,
        judged=verdict.reason,
    )


def _top_first(cell: SimCell, instances: Sequence[int]) -> list[int]:
    """``instances`` by the height of their centre now, highest first (ties: the lower instance number)."""
    poses = cell.object_poses()
    return sorted(instances, key=lambda i: (-round(float(poses[i][2, 3]), 1), i))


def _in_tote(cell: SimCell, instance: int) -> bool:
    """Whether the object still lies in the cluttered tote (a retry is only tried there)."""
    tote = cell.layout.cluttered_tote
    x, y, z = cell.object_poses()[instance][:3, 3] - np.asarray(tote.centre_mm, np.float64)
    return bool(abs(x) < tote.inner_mm[0] / 2 and abs(y) < tote.inner_mm[1] / 2 and -10.0 < z < tote.inner_mm[2])


def run_scene(
    cell: SimCell,
    objects: Sequence[CellObject],
    specs: Sequence[TrialSpec],
    description: CellDescription,
    perceiver_for: PerceiverFactory,
    catalog: Mapping[str, ProductGeometry],
    *,
    seed: int,
    retry: bool = True,
    keyframer: Keyframer | None = None,
    limits: Limits | None = None,
) -> Iterator[TrialRecord]:
    """Clear one scene: ``specs`` (one first attempt per object, any order) tried top-most first, then the failed
    ones retried; each record is yielded as its trial ends."""
    by_instance = {s.instance: s for s in specs}
    if len(by_instance) != len(specs) or any(s.retry for s in specs):
        raise ValueError("specs: one first attempt per object expected")
    started = time.perf_counter()
    cell.reseed([seed, 7])
    camera = load_scene(cell, objects, np.random.default_rng([seed, 8]))
    try:
        slugs = {o.instance: o.product.slug for o in objects}
        perceiver = perceiver_for(camera, slugs)
        bins = BinContents()  # the scene's objects share the shelf's bins
        failed: list[int] = []
        for spec in specs:
            if spec.method is Method.baseline and spec.brand_facing == "down":
                yield not_attempted(spec, slugs[spec.instance])
        remaining = [s.instance for s in specs if not (s.method is Method.baseline and s.brand_facing == "down")]
        while remaining:
            instance = _top_first(cell, remaining)[0]
            remaining.remove(instance)
            record = run_loaded(
                cell, camera, perceiver, by_instance[instance], description, catalog, keyframer, limits, started, bins
            )
            started = time.perf_counter()
            if not record.succeeded:
                failed.append(instance)
            yield record
        if retry:
            for instance in _top_first(cell, [i for i in failed if _in_tote(cell, i)]):
                again = replace(by_instance[instance], retry=True)
                yield run_loaded(cell, camera, perceiver, again, description, catalog, keyframer, limits, bins=bins)
    finally:
        camera.close()
