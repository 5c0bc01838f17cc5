"""The paper's placement state machine (Fig. 3) for both methods, on any cell that offers :class:`PlacementCell`.

The brand-name paper, Sec. V: the baseline — "The grasp is estimated using the brandname segmentation pipeline;
we assume that the transforms from the brandname poses to grasp poses are known for each object and its brandname
(Fig. 3a)"; active manipulation — "we adopt the strategy of using a vacuum gripper to pick an object and place it
in the center of the other uncluttered tote. Then, we conduct another pick-and-place with two-finger gripper (Fig.
3b)", and "If the brandname is invisible, the objects need to be lifted, in order to obtain the brandname
underneath. Then, we perform the second pick-and-place by using a two-finger gripper to reach the designated shelf
(Fig. 3c)."

States (``perceive → plan → pick → check grasp → place → check place``; active first ``perceive object → plan
suction → suction pick → check suction → present``) decide only from what the robot can sense: perception, the
gripper's "object detected", the suction's filtered "well attached", the place check (an operator on a real cell).
Whether a stage succeeded for the record is judged apart, from evidence (:mod:`robot.place_check`). Retries: a
grasp the gripper does not feel is released and tried again from perception, at most ``Limits.grasp_tries``
times; a suction that never attaches likewise, at most ``Limits.suction_tries``; then the machine gives up.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from robot.trial_fsm import Next, State, StateMachine
from robot.trial_record import Method, Transition

PLACED, FAILED = "placed", "failed"


class MotionFailed(RuntimeError):
    """A motion or tool command could not be carried out (out of reach, a protective stop, a jammed gripper)."""


@dataclass(frozen=True)
class Found:
    """What a perception or planning step found (``item``: opaque to the machine) or, when None, why not."""

    item: object | None
    reason: str


class PlacementCell(Protocol):
    """What the machine asks of a cell (simulated or real). Motions raise :class:`MotionFailed`."""

    def now_s(self) -> float: ...

    # the two-finger gripper on the UR5 (the baseline, and the active method's second pick)
    def find_brand(self) -> Found: ...
    def plan_grasp(self, seen: object) -> Found: ...
    def grasp(self, plan: object) -> None: ...  # approach, close, lift
    def grasp_detected(self) -> bool: ...  # the gripper's "object detected" now
    def release_grasp(self) -> None: ...  # open and back off after a grasp that did not hold
    def place(self, plan: object) -> None: ...  # carry to the bin, release brand out, back off
    def place_confirmed(self) -> bool: ...  # the object is in its bin brand out (camera / operator)

    # the suction cup on the UR3 (the active method's first pick)
    def find_object(self) -> Found: ...
    def plan_suction(self, seen: object) -> Found: ...
    def suck(self, plan: object) -> None: ...  # approach, vacuum on, press, lift
    def suction_attached(self) -> bool: ...  # the filtered "well attached" now
    def release_suction(self) -> None: ...  # vacuum off and back off after a suction that did not hold
    def present(self) -> str: ...  # put the object down free of the clutter, brand name where it can be seen; how
    # whether the cup held the object through the presentation: its "well attached" up to the set-down's release,
    # or now, while it holds the object up for the UR5
    def presented(self) -> bool: ...
    # the object lies where the cup set it down, free of the clutter (the UR3 may pick it up again from there)
    def set_down_unseen(self) -> bool: ...
    # the cup holds the object up for the UR5 (turned cup-up, or a side shown)
    def held_up(self) -> bool: ...
    def set_down_held(self) -> str: ...  # the object held up set down in the uncluttered tote instead; how


@dataclass(frozen=True)
class Limits:
    """How often the machine tries again before it gives up."""

    grasp_tries: int = 2
    suction_tries: int = 3
    presentations: int = 2  # an object set down brand-away is picked up and presented once more

    def __post_init__(self) -> None:
        if self.grasp_tries < 1 or self.suction_tries < 1 or self.presentations < 1:
            raise ValueError(
                "grasp_tries, suction_tries, presentations: at least 1, got "
                f"{self.grasp_tries}, {self.suction_tries}, {self.presentations}"
            )


@dataclass
class TrialContext:
    """The machine's working memory for one trial: what it found and planned, how often it tried, which stages
    it entered (``entered``: "first_pick", "pick", "place" in order), and why it failed."""

    cell: PlacementCell
    method: Method
    limits: Limits = field(default_factory=Limits)
    seen: object | None = None
    plan: object | None = None
    grasp_tries: int = 0
    suction_tries: int = 0
    presentations: int = 0
    entered: list[str] = field(default_factory=list)
    failure: str | None = None

    def fail(self, reason: str) -> Next:
        self.failure = reason
        return Next(FAILED, reason)


def _moving(ctx: TrialContext, move: Callable[[], None], ok: Next) -> Next:
    try:
        move()
    except MotionFailed as e:
        return ctx.fail(f"motion: {e}")
    return ok


# --- the two-finger chain -----------------------------------------------------------------------------------------


def _seeing(ctx: TrialContext, found: Found, what: str, then: str) -> Next:
    """A perception state's end: what was seen is kept for planning, or the trial fails saying why not."""
    if found.item is None:
        return ctx.fail(f"{what}: {found.reason}")
    ctx.seen = found.item
    return Next(then, found.reason)


def _planning(ctx: TrialContext, found: Found, what: str, then: str) -> Next:
    """A planning state's end: the plan is kept for the motion, or the trial fails saying why not."""
    if found.item is None:
        return ctx.fail(f"{what}: {found.reason}")
    ctx.plan = found.item
    return Next(then, found.reason)


def _perceive(ctx: TrialContext) -> Next:
    """The brand name's pose for the grasp; in the active method, one not seen where the cup set the object down
    (it settled brand-away: on a side, or the brand face down) sends the object back to the suction, to be picked
    up from the clear tote and presented again (within the presentations' and the suctions' limits)."""
    found = ctx.cell.find_brand()
    again = (
        found.item is None
        and ctx.method is Method.active
        and ctx.presentations < ctx.limits.presentations
        and ctx.suction_tries < ctx.limits.suction_tries
        and ctx.cell.set_down_unseen()
    )
    if again:
        return Next("perceive_object", f"{found.reason} where it was set down: present it again")
    return _seeing(ctx, found, "perceive", "plan")


def _plan(ctx: TrialContext) -> Next:
    """The grasp from the brand name's pose; in the active method, an object the cup holds up that the UR5 cannot
    take there (turned on a side, too wide across the fingers that way, or out of its reach) is set down in the
    uncluttered tote instead, to be seen and grasped from there (within the presentations' limit)."""
    found = ctx.cell.plan_grasp(ctx.seen)
    if (
        found.item is None
        and ctx.method is Method.active
        and ctx.presentations < ctx.limits.presentations
        and ctx.cell.held_up()
    ):
        return Next("set_down", f"{found.reason}: not from the cup, set it down")
    return _planning(ctx, found, "plan", "pick")


def _pick(ctx: TrialContext) -> Next:
    ctx.grasp_tries += 1
    if "pick" not in ctx.entered:
        ctx.entered.append("pick")
    plan = ctx.plan
    return _moving(ctx, lambda: ctx.cell.grasp(plan), Next("check_grasp", f"grasp {ctx.grasp_tries} done"))


def _check_grasp(ctx: TrialContext) -> Next:
    if ctx.cell.grasp_detected():
        return Next("place", "the gripper holds an object")
    if ctx.grasp_tries >= ctx.limits.grasp_tries:
        return ctx.fail(f"grasp lost: gave up after {ctx.grasp_tries} grasps")
    released = _moving(ctx, ctx.cell.release_grasp, Next("perceive", "grasp lost: perceive again"))
    return released if released.target == FAILED else Next("perceive", f"grasp lost: try {ctx.grasp_tries + 1}")


def _place(ctx: TrialContext) -> Next:
    ctx.entered.append("place")
    plan = ctx.plan
    return _moving(ctx, lambda: ctx.cell.place(plan), Next("check_place", "released in the bin"))


def _check_place(ctx: TrialContext) -> Next:
    if ctx.cell.place_confirmed():
        return Next(PLACED, "in its bin, brand name out")
    return ctx.fail("place: not in its bin brand out")


# --- the suction chain (active) -----------------------------------------------------------------------------------


def _perceive_object(ctx: TrialContext) -> Next:
    return _seeing(ctx, ctx.cell.find_object(), "perceive object", "plan_suction")


def _plan_suction(ctx: TrialContext) -> Next:
    return _planning(ctx, ctx.cell.plan_suction(ctx.seen), "plan suction", "suction_pick")


def _suction_pick(ctx: TrialContext) -> Next:
    ctx.suction_tries += 1
    if "first_pick" not in ctx.entered:
        ctx.entered.append("first_pick")
    plan = ctx.plan
    return _moving(ctx, lambda: ctx.cell.suck(plan), Next("check_suction", f"suction {ctx.suction_tries} done"))


def _suck_again(ctx: TrialContext, why: str, gave_up: str) -> Next:
    """Vacuum off, the arm home, and the suction pick again from perception; or, at the suctions' limit, give up
    saying ``gave_up``."""
    if ctx.suction_tries >= ctx.limits.suction_tries:
        return ctx.fail(gave_up)
    released = _moving(ctx, ctx.cell.release_suction, Next("perceive_object", ""))
    if released.target == FAILED:
        return released
    return Next("perceive_object", f"{why}: try {ctx.suction_tries + 1}")


def _check_suction(ctx: TrialContext) -> Next:
    if ctx.cell.suction_attached():
        return Next("present", "well attached")
    return _suck_again(ctx, "not attached", f"suction never attached: gave up after {ctx.suction_tries} tries")


def _presenting(ctx: TrialContext, move: Callable[[], str]) -> Next:
    """A presentation (counted against the limit) by ``move``, which says how it went."""
    ctx.presentations += 1
    try:
        how = move()
    except MotionFailed as e:
        return ctx.fail(f"motion: {e}")
    return Next("check_presented", how)


def _present(ctx: TrialContext) -> Next:
    return _presenting(ctx, ctx.cell.present)


def _set_down(ctx: TrialContext) -> Next:
    return _presenting(ctx, ctx.cell.set_down_held)


def _check_presented(ctx: TrialContext) -> Next:
    """The cup may lose the object on the way (a side view holds it sideways, a turn swings it): then it is back
    in the clutter, or wherever it fell, and the suction pick starts again from perception, as after a suction
    that did not attach (the same limit)."""
    if ctx.cell.presented():
        return Next("perceive", "the cup held it through the presentation")
    lost = "the cup lost the object while presenting it"
    return _suck_again(ctx, lost, f"{lost}: gave up after {ctx.suction_tries} suctions")


def placement_machine(method: Method) -> StateMachine[TrialContext]:
    """The machine of ``method``: the baseline starts at ``perceive``, the active method at ``perceive_object``."""
    two_finger = [
        State[TrialContext]("perceive", _perceive),
        State[TrialContext]("plan", _plan),
        State[TrialContext]("pick", _pick),
        State[TrialContext]("check_grasp", _check_grasp),
        State[TrialContext]("place", _place),
        State[TrialContext]("check_place", _check_place),
    ]
    if method is Method.baseline:
        return StateMachine(two_finger, "perceive", (PLACED, FAILED))
    suction = [
        State[TrialContext]("perceive_object", _perceive_object),
        State[TrialContext]("plan_suction", _plan_suction),
        State[TrialContext]("suction_pick", _suction_pick),
        State[TrialContext]("check_suction", _check_suction),
        State[TrialContext]("present", _present),
        State[TrialContext]("check_presented", _check_presented),
        State[TrialContext]("set_down", _set_down),
    ]
    return StateMachine(suction + two_finger, "perceive_object", (PLACED, FAILED))


def run_machine(ctx: TrialContext, seconds: dict[str, float] | None = None) -> list[Transition]:
    """Run ``ctx.method``'s machine on ``ctx.cell`` until it places the object or gives up; the wall time spent in
    each state is added to ``seconds`` where given."""
    machine = placement_machine(ctx.method)
    transitions = machine.run(ctx, ctx.cell.now_s)
    if seconds is not None:
        for state, s in machine.seconds.items():
            seconds[state] = seconds.get(state, 0.0) + s
    return transitions
