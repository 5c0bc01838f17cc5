"""A trial's outcome per stage, from its evidence (the physics in the simulation, the tools' signals and the operator
on a real cell), never from what the state machine believed; and why it failed, in words. One definition for the
simulated and the real runner.

The brand-name paper's measures: "Pick Succ.: The picking stage is success if the robot can grasp the object without
dropping it before placing it"; "“First Pick Succ.,” if the suction cup stably suck the item without dropping it";
and the place, in the designated bin with the brand name facing out.
"""

from __future__ import annotations

from collections.abc import Sequence

from robot.chain_cell import Evidence
from robot.trial_record import Method, Stage


def stage_outcomes(
    method: Method, entered: Sequence[str], evidence: Evidence, place_ok: bool
) -> dict[Stage, bool | None]:
    """The outcome of each of ``method``'s stages: a pick whose tool the evidence saw hold the object from lift to
    release, a place judged good (``place_ok``) after such a pick — a product that slipped from the fingers and
    landed in the bin anyway was not placed; None for a stage the trial never reached (the active method's second
    pick and place after a first pick that failed)."""
    picked = "pick" in entered and evidence.stage_held("pick")
    placed = picked and "place" in entered and place_ok
    if method is Method.baseline:
        return {Stage.pick: picked, Stage.place: placed}
    reached = "pick" in entered
    return {
        Stage.first_pick: "first_pick" in entered and evidence.stage_held("first_pick"),
        Stage.second_pick: picked if reached else None,
        Stage.place: placed if reached else None,
    }


def lost(evidence: Evidence, entered: Sequence[str], t0: float) -> str | None:
    """Which tool the evidence saw lose the object and when (s since the trial began, ``t0`` on the cell's clock),
    for a pick judged lost though the machine went on to the next stage believing it held."""
    for stage, tool, then in (("first_pick", "cup", "pick"), ("pick", "gripper", "place")):
        if stage in entered and then in entered and not evidence.stage_held(stage):
            at = evidence.lost_at_s(stage)
            when = f" at t = {at - t0:.2f} s" if at is not None else ""
            return f"the {tool} lost the object{when}"
    return None


def failure(machine: str | None, judged: str | None, lost: str | None = None) -> str | None:
    """Why a trial failed: the machine's reason, with the judge's where the machine only knows the place failed;
    a pick the evidence judged lost leads (the machine may have gone on to a place it believed in)."""
    if machine is not None and machine.startswith("place: ") and judged:
        machine = f"place: {judged}"
    if lost is not None:
        return f"{lost}; then {machine or judged}" if (machine or judged) else lost
    return machine or judged
