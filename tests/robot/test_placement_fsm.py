"""The placement state machine on scripted sensor sequences, no physics: what it does when a grasp is lost, a
suction never attaches, a motion fails, the place is not confirmed."""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence

import pytest

from robot.placement_fsm import FAILED, PLACED, Found, Limits, MotionFailed, TrialContext, run_machine
from robot.trial_fsm import MachineError, Next, State, StateMachine
from robot.trial_record import Method


def _script(answers: Sequence[bool]) -> Iterator[bool]:
    """The answers in order, then the last one for ever."""
    return itertools.chain(answers, itertools.repeat(answers[-1]))


class ScriptedCell:
    """A cell whose sensors answer from scripts, one answer per question (the last repeats); every command is
    logged; each command advances the clock by one second."""

    def __init__(
        self,
        grasp: Sequence[bool] = (True,),
        suction: Sequence[bool] = (True,),
        brand: Sequence[bool] = (True,),
        placed: bool = True,
        fail_motion: str | None = None,
        presented: Sequence[bool] = (True,),
        set_down: bool = False,
        plan: Sequence[bool] = (True,),
        held_up: bool = False,
    ) -> None:
        self._plan = _script(plan)
        self._held_up = held_up  # presentations hold the object up for the UR5 (until it is set down)
        self._grasp = _script(grasp)
        self._presented = _script(presented)
        self._suction = _script(suction)
        self._brand = _script(brand)
        self._placed = placed
        self._set_down = set_down  # presentations set the object down in the clear tote
        self._fail = fail_motion
        self.log: list[str] = []
        self.t = 0.0

    def _do(self, what: str) -> None:
        self.t += 1.0
        self.log.append(what)
        if what == self._fail:
            raise MotionFailed(f"{what} out of reach")

    def now_s(self) -> float:
        return self.t

    def find_brand(self) -> Found:
        self._do("find_brand")
        return Found("brand", "seen") if next(self._brand) else Found(None, "no brand name of the target seen")

    def plan_grasp(self, seen: object) -> Found:
        self._do("plan_grasp")
        return Found(("grasp", seen), "planned") if next(self._plan) else Found(None, "too wide across the fingers")

    def grasp(self, plan: object) -> None:
        self._do("grasp")

    def grasp_detected(self) -> bool:
        return next(self._grasp)

    def release_grasp(self) -> None:
        self._do("release_grasp")

    def place(self, plan: object) -> None:
        self._do("place")

    def place_confirmed(self) -> bool:
        return self._placed

    def find_object(self) -> Found:
        self._do("find_object")
        return Found("object", "seen")

    def plan_suction(self, seen: object) -> Found:
        self._do("plan_suction")
        return Found(("point", seen), "planned")

    def suck(self, plan: object) -> None:
        self._do("suck")

    def suction_attached(self) -> bool:
        return next(self._suction)

    def release_suction(self) -> None:
        self._do("release_suction")

    def present(self) -> str:
        self._do("present")
        return "put down in the uncluttered tote"

    def set_down_unseen(self) -> bool:
        return self._set_down

    def presented(self) -> bool:
        return next(self._presented)

    def held_up(self) -> bool:
        return self._held_up

    def set_down_held(self) -> str:
        self._do("set_down_held")
        self._held_up = False
        return "set down in the uncluttered tote"


def _run(cell: ScriptedCell, method: Method, limits: Limits | None = None) -> tuple[TrialContext, list[str]]:
    ctx = TrialContext(cell, method, limits or Limits())
    transitions = run_machine(ctx)
    return ctx, [f"{t.source}>{t.target}" for t in transitions]


def test_a_baseline_trial_runs_the_papers_sequence() -> None:
    cell = ScriptedCell()
    ctx, path = _run(cell, Method.baseline)
    assert path == [
        "perceive>plan",
        "plan>pick",
        "pick>check_grasp",
        "check_grasp>place",
        "place>check_place",
        f"check_place>{PLACED}",
    ]
    assert ctx.entered == ["pick", "place"] and ctx.failure is None


def test_transitions_carry_the_cells_clock_and_a_reason() -> None:
    cell = ScriptedCell()
    transitions = run_machine(TrialContext(cell, Method.baseline))
    times = [t.t_s for t in transitions]
    assert times == sorted(times) and times[-1] == cell.t
    assert all(t.reason for t in transitions)


def test_a_grasp_lost_during_the_lift_is_released_and_retried_from_perception() -> None:
    cell = ScriptedCell(grasp=(False, True))
    ctx, path = _run(cell, Method.baseline)
    assert path[:5] == ["perceive>plan", "plan>pick", "pick>check_grasp", "check_grasp>perceive", "perceive>plan"]
    assert path[-1] == f"check_place>{PLACED}"
    assert cell.log.count("grasp") == 2 and "release_grasp" in cell.log
    assert ctx.grasp_tries == 2


def test_grasps_that_keep_failing_give_up_after_the_limit() -> None:
    cell = ScriptedCell(grasp=(False, False, False, False))
    ctx, path = _run(cell, Method.baseline, Limits(grasp_tries=3))
    assert path[-1] == f"check_grasp>{FAILED}"
    assert cell.log.count("grasp") == 3 and "place" not in cell.log
    assert ctx.failure == "grasp lost: gave up after 3 grasps"
    assert ctx.entered == ["pick"]


def test_suction_that_never_attaches_gives_up_after_n_and_never_reaches_the_gripper() -> None:
    cell = ScriptedCell(suction=(False,) * 5)
    ctx, path = _run(cell, Method.active, Limits(suction_tries=3))
    assert cell.log.count("suck") == 3 and cell.log.count("release_suction") == 2
    assert path[-1] == f"check_suction>{FAILED}"
    assert "grasp" not in cell.log and "present" not in cell.log
    assert ctx.failure is not None and "gave up after 3" in ctx.failure
    assert ctx.entered == ["first_pick"]


def test_an_active_trial_presents_the_object_then_picks_it_again_and_places_it() -> None:
    cell = ScriptedCell(suction=(False, True))
    ctx, path = _run(cell, Method.active)
    assert cell.log == [
        "find_object",
        "plan_suction",
        "suck",
        "release_suction",
        "find_object",
        "plan_suction",
        "suck",
        "present",
        "find_brand",
        "plan_grasp",
        "grasp",
        "place",
    ]
    assert "check_suction>present" in path and "present>check_presented" in path and "check_presented>perceive" in path
    assert ctx.entered == ["first_pick", "pick", "place"] and path[-1].endswith(PLACED)


def test_an_object_the_cup_lost_while_presenting_it_is_sucked_again_then_given_up_after_n() -> None:
    cell = ScriptedCell(presented=(False, True))
    ctx, path = _run(cell, Method.active)
    assert "check_presented>perceive_object" in path and path[-1].endswith(PLACED)
    assert cell.log.count("suck") == 2 and cell.log.count("present") == 2
    assert cell.log.index("release_suction") == cell.log.index("present") + 1  # vacuum off, home, look again
    assert ctx.suction_tries == 2
    # lost every time: the suctions' limit ends it, with the reason
    cell = ScriptedCell(presented=(False,))
    ctx, path = _run(cell, Method.active, Limits(suction_tries=3))
    assert path[-1] == f"check_presented>{FAILED}" and cell.log.count("present") == 3
    assert ctx.failure == "the cup lost the object while presenting it: gave up after 3 suctions"
    assert "grasp" not in cell.log


def test_an_object_set_down_brand_away_is_presented_again_then_given_up() -> None:
    """The brand name not seen where the cup set the object down: picked up from there and presented once more."""
    cell = ScriptedCell(brand=(False, True), set_down=True)
    ctx, path = _run(cell, Method.active)
    assert "perceive>perceive_object" in path and path[-1].endswith(PLACED)
    assert cell.log.count("present") == 2 and cell.log.count("find_brand") == 2
    assert ctx.presentations == 2 and ctx.entered == ["first_pick", "pick", "place"]
    # never seen: after the presentations' limit the trial fails at perception, saying why
    cell = ScriptedCell(brand=(False,), set_down=True)
    ctx, path = _run(cell, Method.active)
    assert path[-1] == f"perceive>{FAILED}" and cell.log.count("present") == 2
    assert ctx.failure == "perceive: no brand name of the target seen"
    # held up for the UR5 instead (not set down): no second presentation
    cell = ScriptedCell(brand=(False,))
    ctx, path = _run(cell, Method.active)
    assert cell.log.count("present") == 1 and path[-1] == f"perceive>{FAILED}"


def test_no_brand_name_seen_fails_at_perception_without_moving() -> None:
    cell = ScriptedCell(brand=(False,))
    ctx, path = _run(cell, Method.baseline)
    assert path == [f"perceive>{FAILED}"] and cell.log == ["find_brand"]
    assert ctx.failure == "perceive: no brand name of the target seen" and ctx.entered == []


def test_a_motion_that_fails_ends_the_trial_with_its_reason() -> None:
    cell = ScriptedCell(fail_motion="place")
    ctx, path = _run(cell, Method.baseline)
    assert path[-1] == f"place>{FAILED}"
    assert ctx.failure == "motion: place out of reach"


def test_an_unconfirmed_place_fails_at_the_check() -> None:
    ctx, path = _run(ScriptedCell(placed=False), Method.baseline)
    assert path[-1] == f"check_place>{FAILED}" and ctx.entered == ["pick", "place"]


def test_the_machine_refuses_unknown_targets_and_endless_loops() -> None:
    looping = StateMachine([State[int]("a", lambda c: Next("a", "again"))], "a", ("end",), max_steps=5)
    with pytest.raises(MachineError, match="no final state after 5"):
        looping.run(0, lambda: 0.0)
    lost = StateMachine([State[int]("a", lambda c: Next("nowhere", "?"))], "a", ("end",))
    with pytest.raises(MachineError, match="nowhere"):
        lost.run(0, lambda: 0.0)
    with pytest.raises(ValueError, match="start"):
        StateMachine([State[int]("a", lambda c: Next("end", ""))], "b", ("end",))


def test_enter_and_exit_run_around_every_execution() -> None:
    calls: list[str] = []
    states = [
        State[list[str]](
            "a", lambda c: Next("b", "go"), enter=lambda c: c.append("enter a"), exit=lambda c: c.append("exit a")
        ),
        State[list[str]](
            "b", lambda c: Next("end", "done"), enter=lambda c: c.append("enter b"), exit=lambda c: c.append("exit b")
        ),
    ]
    StateMachine(states, "a", ("end",)).run(calls, lambda: 0.0)
    assert calls == ["enter a", "exit a", "enter b", "exit b"]


def test_an_object_held_up_the_ur5_cannot_grasp_is_set_down_and_grasped_from_the_clear_tote() -> None:
    cell = ScriptedCell(plan=(False, True), held_up=True)
    ctx, path = _run(cell, Method.active)
    assert path[5:] == [
        "check_presented>perceive", "perceive>plan", "plan>set_down", "set_down>check_presented",
        "check_presented>perceive", "perceive>plan", "plan>pick", "pick>check_grasp", "check_grasp>place",
        "place>check_place", f"check_place>{PLACED}",
    ]  # fmt: skip
    assert cell.log.count("set_down_held") == 1 and ctx.presentations == 2 and ctx.failure is None


def test_a_grasp_never_planned_fails_once_the_presentations_are_spent_and_the_baseline_never_sets_down() -> None:
    held = ScriptedCell(plan=(False,), held_up=True)
    ctx, path = _run(held, Method.active, Limits(presentations=2))
    assert path.count("plan>set_down") == 1 and path[-1] == f"plan>{FAILED}"
    assert ctx.failure == "plan: too wide across the fingers"
    alone = ScriptedCell(plan=(False,), held_up=True)
    ctx, path = _run(alone, Method.baseline)
    assert path == ["perceive>plan", f"plan>{FAILED}"] and "set_down_held" not in alone.log
