"""What one placement trial leaves behind: the record the runner hands to the catalog and the report reads.

The brand-name paper's Table III metrics (Sec. VII-B): "Pick Succ.: The picking stage is success if the robot can
grasp the object without dropping it before placing it. Place Succ.: The placement stage is success if the object
is put in the designated bin with brandname facing outward", and for active manipulation "“First Pick Succ.,” if
the suction cup stably suck the item without dropping it. The “Second Pick Succ.” follows the baseline “Pick
Succ.”".

A stage's outcome is ``True`` (succeeded), ``False`` (tried and failed) or ``None`` (never reached, or — for the
baseline on a brand-down object — not attempted, the paper's ``-``). Times are seconds: ``t_s`` of a transition
is simulated (or wall, on a real cell) time since the trial began; ``seconds`` are wall-clock seconds per state.
Poses are 4×4 ``T_world_obj`` in millimetres, the cell's world frame.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any


class Method(enum.StrEnum):
    """The paper's two end-to-end methods (Sec. V): the UR5 alone, or the UR3's suction pick first."""

    baseline = "baseline"
    active = "active"


class Stage(enum.StrEnum):
    """The stages Table III scores."""

    pick = "pick"  # baseline: the two-finger pick
    place = "place"  # both: in the designated bin, brand name out
    first_pick = "first_pick"  # active: the suction pick out of the clutter
    second_pick = "second_pick"  # active: the two-finger pick after the object was put down free of the clutter


STAGES: Mapping[Method, tuple[Stage, ...]] = {
    Method.baseline: (Stage.pick, Stage.place),
    Method.active: (Stage.first_pick, Stage.second_pick, Stage.place),
}


@dataclass(frozen=True)
class Transition:
    """One step of the state machine: from ``source`` to ``target`` at ``t_s`` (s since the trial began), and why."""

    t_s: float
    source: str
    target: str
    reason: str


@dataclass(frozen=True)
class TrialRecord:
    """One trial: ``method`` on object ``instance`` of benchmark scene ``scene`` (of ``subset``, its brand name
    ``brand_facing`` "up" or "down"), aimed at ``bin``; ``outcomes`` per stage of :data:`STAGES` (None: not
    reached / not attempted); ``attempted`` False when the method cannot try the object at all (the baseline on a
    brand-down object); ``retry`` True for the retry of a failed item at the end of a run; the state machine's
    ``transitions``; sensor ``traces`` by name (rows of numbers, first column the time in s, see the runner for the
    columns); wall ``seconds`` per state; ``sim_seconds`` of simulated time; where the object ended
    (``final_T_world_obj``, mm) and where it was judged to be (``final_place``: a bin's name, "tote", "floor", ...);
    ``keyframes``: PNG bytes by moment ("perceive", "grasp", "lift", "place"), stored as blobs by the catalog."""

    method: Method
    scene: str
    instance: int
    product_slug: str
    subset: str
    brand_facing: str
    bin: str
    seed: int
    perception: str
    attempted: bool
    outcomes: Mapping[Stage, bool | None]
    retry: bool = False
    transitions: Sequence[Transition] = ()
    traces: Mapping[str, Sequence[Sequence[float]]] = field(default_factory=dict)
    seconds: Mapping[str, float] = field(default_factory=dict)
    sim_seconds: float = 0.0
    final_T_world_obj: Sequence[Sequence[float]] | None = None
    final_place: str | None = None
    failure: str | None = None
    keyframes: Mapping[str, bytes] = field(default_factory=dict)

    def __post_init__(self) -> None:
        expected = set(STAGES[self.method])
        if set(self.outcomes) != expected:
            raise ValueError(
                f"outcomes: {self.method.value} scores {sorted(s.value for s in expected)}, "
                f"got {sorted(str(s) for s in self.outcomes)}"
            )
        if self.brand_facing not in ("up", "down"):
            raise ValueError(f"brand_facing: 'up' or 'down', got {self.brand_facing!r}")
        if not self.attempted and any(v is not None for v in self.outcomes.values()):
            raise ValueError("outcomes: a trial that was not attempted has no outcome")
        if not math.isfinite(self.sim_seconds) or self.sim_seconds < 0:
            raise ValueError(f"sim_seconds: a finite time ≥ 0, got {self.sim_seconds}")

    @property
    def succeeded(self) -> bool:
        """The trial's end result: the object placed brand out in its bin."""
        return self.outcomes.get(Stage.place) is True

    def outcomes_json(self) -> dict[str, bool | None]:
        return {s.value: v for s, v in self.outcomes.items()}

    def transitions_json(self) -> list[dict[str, Any]]:
        return [asdict(t) for t in self.transitions]
