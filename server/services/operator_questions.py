"""The questions a real cell's trial run asks its operator in the browser, and the operator who asks them
(:class:`BrowserOperator`, a :class:`robot.operator.Operator`): each question is a row of ``operator_questions``
the trials page shows with its Yes / No buttons; the runner waits for the answer. An answered question is never
answered again (a second answer is a conflict: two people at two screens), and an open question of a run that was
stopped is closed unanswered when the run asks its next one.

Units: seconds (waits and polls).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from datetime import UTC, datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from robot.operator import InTote, LayOut, OperatorStopped, PlaceQuestion
from server.db.engine import Database
from server.db.models import OperatorQuestion, TrialRun, User
from server.schemas.trials import OperatorQuestionOut
from server.services.errors import Conflict, NotFound
from server.services.queries import get_or_404

log = logging.getLogger(__name__)

KINDS = ("lay_out", "place", "in_tote")


def _out(q: OperatorQuestion) -> OperatorQuestionOut:
    return OperatorQuestionOut.model_validate(q, from_attributes=True)


def ask(session: Session, run_id: int, kind: str, scene: str, instance: int | None, text: str) -> OperatorQuestion:
    """A new open question of run ``run_id``; flushed, not committed."""
    if kind not in KINDS:
        raise ValueError(f"kind: one of {KINDS}, got {kind!r}")
    get_or_404(session, TrialRun, run_id, "trial run")
    question = OperatorQuestion(run_id=run_id, kind=kind, scene=scene, instance=instance, text=text)
    session.add(question)
    session.flush()
    return question


def open_questions(session: Session, run_id: int | None = None) -> list[OperatorQuestionOut]:
    """The questions waiting for an answer (of run ``run_id``), oldest first."""
    stmt = select(OperatorQuestion).where(OperatorQuestion.answer.is_(None)).order_by(OperatorQuestion.id)
    if run_id is not None:
        stmt = stmt.where(OperatorQuestion.run_id == run_id)
    return [_out(q) for q in session.scalars(stmt)]


def answer(session: Session, question_id: int, yes: bool, user: User | None) -> OperatorQuestionOut:
    """Answer question ``question_id`` (yes / no) as ``user``; :class:`Conflict` if it was answered already. The row
    is locked while it is checked, so of two answers at once one wins and the other is told. Committed."""
    question = session.scalar(select(OperatorQuestion).where(OperatorQuestion.id == question_id).with_for_update())
    if question is None:
        raise NotFound("operator question", question_id)
    if question.answer is not None:
        said = "yes" if question.answer else "no"
        raise Conflict(f"operator question {question_id} was answered already ({said})", current=_out(question))
    question.answer = yes
    question.answered_at = datetime.now(UTC)
    question.answered_by_id = user.id if user is not None else None
    out = _out(question)
    session.commit()
    log.info("operator question %d (%s, %s): %s", question.id, question.kind, question.scene, yes)
    return out


class BrowserOperator:
    """The operator answering on the trials page, for the run :meth:`begin` names: each question is stored and
    polled every ``poll_s`` until answered, at most ``timeout_s`` (None: for as long as it takes; then
    :class:`robot.operator.OperatorStopped`). ``tell`` shows where the questions are waiting."""

    def __init__(
        self,
        db: Database,
        *,
        poll_s: float = 0.5,
        timeout_s: float | None = None,
        tell: Callable[[str], None] = log.info,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.db = db
        self.run_id: int | None = None
        self.poll_s, self.timeout_s = poll_s, timeout_s
        self.tell, self.sleep = tell, sleep

    def begin(self, run_id: int) -> None:
        self.run_id = run_id
        self.tell(f"trial run {run_id}: the operator's questions wait on the trials page (/trials)")

    def _ask(self, kind: str, scene: str, instance: int | None, text: str) -> bool:
        if self.run_id is None:
            raise RuntimeError("BrowserOperator: begin(run_id) first")
        with self.db.write_session() as session:
            # a question the run left open when it was stopped is not the one to answer now
            for stale in session.scalars(
                select(OperatorQuestion).where(
                    OperatorQuestion.run_id == self.run_id, OperatorQuestion.answer.is_(None)
                )
            ):
                session.delete(stale)
            question_id = ask(session, self.run_id, kind, scene, instance, text).id
            session.commit()
        self.tell(f"waiting for the answer on the trials page (question {question_id}): {text}")
        start = time.monotonic()
        while True:
            with self.db.read_session() as session:
                got = session.get(OperatorQuestion, question_id)
                if got is None:
                    raise OperatorStopped(f"question {question_id} was withdrawn")
                if got.answer is not None:
                    return bool(got.answer)
            if self.timeout_s is not None and time.monotonic() - start > self.timeout_s:
                raise OperatorStopped(f"no answer in {self.timeout_s:g} s to: {text}")
            self.sleep(self.poll_s)

    def lay_out(self, job: LayOut) -> None:
        if not self._ask("lay_out", job.scene, None, job.text()):
            raise OperatorStopped(f"scene {job.scene} was not laid out")

    def confirm_place(self, question: PlaceQuestion) -> bool:
        return self._ask("place", question.scene, question.instance, question.text())

    def still_in_tote(self, question: InTote) -> bool:
        return self._ask("in_tote", question.scene, question.instance, question.text())
