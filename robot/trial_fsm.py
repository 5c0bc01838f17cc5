"""A small explicit finite state machine: states with enter / execute / exit, every transition logged with its time
and reason.

The brand-name paper's Fig. 3: "The action sequences are determined by brandname affordance and grasp prediction that
trigger the perception-driven finite state machine." :mod:`robot.placement_fsm` builds that machine's states on this
one; nothing here knows about robots.

Times are seconds from the context's clock (simulated time in the simulated cell, wall time on a real one).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

from robot.trial_record import Transition

log = logging.getLogger(__name__)

C = TypeVar("C")


@dataclass(frozen=True)
class Next:
    """What a state's ``execute`` decided: the state to go to and why."""

    target: str
    reason: str


class State(Generic[C]):
    """One state: ``execute`` runs the state's work on the context and returns where to go; ``enter`` and ``exit``
    run around it (sensor resets, releasing what the state held). Subclass, or pass the functions."""

    def __init__(
        self,
        name: str,
        execute: Callable[[C], Next],
        enter: Callable[[C], None] | None = None,
        exit: Callable[[C], None] | None = None,
    ) -> None:
        if not name:
            raise ValueError("name: a state needs a name")
        self.name = name
        self._execute = execute
        self._enter = enter
        self._exit = exit

    def enter(self, ctx: C) -> None:
        if self._enter is not None:
            self._enter(ctx)

    def execute(self, ctx: C) -> Next:
        return self._execute(ctx)

    def exit(self, ctx: C) -> None:
        if self._exit is not None:
            self._exit(ctx)


class MachineError(RuntimeError):
    """The machine itself went wrong (an unknown target, a loop past ``max_steps``): a bug, not a failed trial."""


class StateMachine(Generic[C]):
    """States by name, a ``start`` state and the ``final`` ones (entered, never executed). :meth:`run` executes from
    ``start`` until a final state and returns the transitions in order; ``max_steps`` bounds a machine whose
    retries never end."""

    def __init__(self, states: Sequence[State[C]], start: str, final: Collection[str], max_steps: int = 200) -> None:
        self.states = {s.name: s for s in states}
        if len(self.states) != len(states):
            raise ValueError(f"states: names must be distinct, got {[s.name for s in states]}")
        if start not in self.states:
            raise ValueError(f"start: {start!r} is not a state ({', '.join(self.states)})")
        if not final:
            raise ValueError("final: at least one final state")
        self.start = start
        self.final = frozenset(final)
        self.max_steps = max_steps
        self.seconds: dict[str, float] = {}  # wall-clock seconds spent in each state during the last run

    def run(self, ctx: C, clock: Callable[[], float]) -> list[Transition]:
        log_: list[Transition] = []
        self.seconds = {}
        current = self.start
        self.states[current].enter(ctx)
        for _ in range(self.max_steps):
            state = self.states[current]
            began = time.perf_counter()
            try:
                step = state.execute(ctx)
            finally:
                state.exit(ctx)
                self.seconds[current] = self.seconds.get(current, 0.0) + time.perf_counter() - began
            if step.target not in self.states and step.target not in self.final:
                raise MachineError(f"{current} → {step.target!r}: no such state")
            log_.append(Transition(round(clock(), 4), current, step.target, step.reason))
            log.debug("%.2f s %s → %s: %s", clock(), current, step.target, step.reason)
            current = step.target
            if current in self.final:
                return log_
            self.states[current].enter(ctx)
        raise MachineError(f"no final state after {self.max_steps} steps (last: {current})")
