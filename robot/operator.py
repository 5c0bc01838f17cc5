"""The operator of a real cell, as the trials runner asks: lay out a benchmark scene in the cluttered tote, confirm
each place, say whether a failed item still lies in the tote for its retry. The brand-name paper's place outcome on
a real cell is a person's judgement: "the robot should put it in the designated bin with the brandname facing
outward" — here within 45° of the bin's opening, the simulation's rule (:func:`robot.place_check.judge_place`).

At the prompt (:class:`PromptOperator`) or in the browser (:class:`server.services.operator_questions`'s
operator, answering on the trials page).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

log = logging.getLogger(__name__)

YES, NO = ("y", "yes"), ("n", "no")


@dataclass(frozen=True)
class LayOut:
    """A scene to lay out: its name and its objects (instance, product slug), as the benchmark stores them."""

    scene: str
    objects: tuple[tuple[int, str], ...]

    def text(self) -> str:
        items = ", ".join(f"{slug} (object {i})" for i, slug in self.objects)
        return (
            f"Lay out scene {self.scene} in the cluttered tote as its benchmark picture shows: {items}. "
            "Keep clear of both arms."
        )


@dataclass(frozen=True)
class PlaceQuestion:
    """Where the operator looks after a place: object ``instance`` (``product_slug``) of ``scene``, meant for bin
    ``bin_name``."""

    scene: str
    instance: int
    product_slug: str
    bin_name: str
    retry: bool = False

    def text(self) -> str:
        again = " (its retry)" if self.retry else ""
        return (
            f"Is {self.product_slug} (object {self.instance} of scene {self.scene}{again}) in bin {self.bin_name} "
            "with its brand name facing out of the bin (within 45°)?"
        )


@dataclass(frozen=True)
class InTote:
    """Whether a failed item still lies in the cluttered tote, for its retry at the scene's end."""

    scene: str
    instance: int
    product_slug: str

    def text(self) -> str:
        return (
            f"Does {self.product_slug} (object {self.instance} of scene {self.scene}) still lie in the cluttered "
            "tote, where the robot can try it again?"
        )


class Operator(Protocol):
    def begin(self, run_id: int) -> None:
        """The run (the catalog's trial run id) whose questions follow."""
        ...

    def lay_out(self, job: LayOut) -> None:
        """Return once the scene is laid out (a refusal raises :class:`OperatorStopped`)."""
        ...

    def confirm_place(self, question: PlaceQuestion) -> bool: ...

    def still_in_tote(self, question: InTote) -> bool: ...


class OperatorStopped(RuntimeError):
    """The operator stopped the run (or no answer came): the finished trials are kept, a re-run continues."""


class PromptOperator:
    """The operator at a terminal: ``tell`` shows a line, ``ask`` shows a question and returns the answer typed
    (``input`` and ``print`` at a real terminal; the CLI passes typer's)."""

    def __init__(self, ask: Callable[[str], str], tell: Callable[[str], None]) -> None:
        self.ask, self.tell = ask, tell

    def _yes_no(self, question: str) -> bool:
        while True:
            try:
                answer = self.ask(f"{question} [y/n] ").strip().lower()
            except EOFError:
                raise OperatorStopped(f"no answer to: {question}") from None
            if answer in YES:
                return True
            if answer in NO:
                return False
            self.tell(f"please answer y or n, not {answer!r}")

    def begin(self, run_id: int) -> None:
        self.tell(f"trial run {run_id}: answer y or n; end the input (Ctrl-D) to stop, every finished trial is kept")

    def lay_out(self, job: LayOut) -> None:
        self.tell(job.text())
        if not self._yes_no("Is the scene laid out and the cell clear?"):
            raise OperatorStopped(f"scene {job.scene} was not laid out")

    def confirm_place(self, question: PlaceQuestion) -> bool:
        return self._yes_no(question.text())

    def still_in_tote(self, question: InTote) -> bool:
        return self._yes_no(question.text())
