"""The operator's questions in the catalog: a browser operator waits for the answer given on the trials page, an
answered question is never answered twice, a question left open by a stopped run is withdrawn at the next one."""

from __future__ import annotations

import threading
import time

import pytest

from robot.operator import LayOut, OperatorStopped, PlaceQuestion
from server.blobs import BlobStore
from server.db.engine import Database
from server.services.errors import Conflict, NotFound
from server.services.operator_questions import BrowserOperator, answer, ask, open_questions
from server.services.trials_store import open_run
from tests.server.trial_bench import trial_bench

QUESTION = PlaceQuestion("single-1-000", 1, "demo-iris", "A1")


@pytest.fixture
def run_id(database: Database, blobs: BlobStore) -> int:
    with database.write_session() as session:
        trial_bench(session, blobs)
        run = open_run(session, "simbench", "baseline", "fcn", None, 100, {"name": "paper", "real": True}, None)
        session.commit()
        return run.id


def _wait_open(database: Database, run_id: int, kind: str) -> int:
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        with database.read_session() as session:
            waiting = [q for q in open_questions(session, run_id) if q.kind == kind]
        if waiting:
            return waiting[0].id
        time.sleep(0.02)
    raise AssertionError("no question was asked")


def test_the_browser_operator_waits_for_the_answer_given_on_the_page(database: Database, run_id: int) -> None:
    operator = BrowserOperator(database, poll_s=0.02)
    operator.begin(run_id)
    got: list[bool] = []
    thread = threading.Thread(target=lambda: got.append(operator.confirm_place(QUESTION)))
    thread.start()
    qid = _wait_open(database, run_id, "place")
    assert not got  # still waiting
    with database.write_session() as session:
        out = answer(session, qid, True, None)
    thread.join(timeout=10)
    assert got == [True] and out.answer is True and out.answered_at is not None
    with database.write_session() as session:
        with pytest.raises(Conflict, match="answered already \\(yes\\)"):
            answer(session, qid, False, None)
        with pytest.raises(NotFound):
            answer(session, qid + 100, True, None)
        assert open_questions(session, run_id) == []


def test_a_scene_not_laid_out_stops_the_run_and_a_stale_question_is_withdrawn(database: Database, run_id: int) -> None:
    operator = BrowserOperator(database, poll_s=0.02, timeout_s=0.2)
    operator.begin(run_id)
    with pytest.raises(OperatorStopped, match=r"no answer in 0\.2 s"):
        operator.confirm_place(QUESTION)
    with database.read_session() as session:
        (stale,) = open_questions(session, run_id)
    refused: list[BaseException] = []

    def lay_out() -> None:
        try:
            operator.lay_out(LayOut("single-1-000", ((1, "demo-iris"),)))
        except OperatorStopped as e:
            refused.append(e)

    operator.timeout_s = None
    thread = threading.Thread(target=lay_out)
    thread.start()
    qid = _wait_open(database, run_id, "lay_out")
    assert qid != stale.id  # the unanswered place question of the stopped wait is gone
    with database.write_session() as session:
        assert [q.kind for q in open_questions(session, run_id)] == ["lay_out"]
        answer(session, qid, False, None)
    thread.join(timeout=10)
    assert refused and "was not laid out" in str(refused[0])


def test_a_question_needs_a_run_and_a_kind(database: Database, run_id: int) -> None:
    with database.write_session() as session:
        with pytest.raises(NotFound):
            ask(session, run_id + 1, "place", "s", 1, "?")
        with pytest.raises(ValueError, match="kind"):
            ask(session, run_id, "dance", "s", 1, "?")
    with pytest.raises(RuntimeError, match="begin"):
        BrowserOperator(database).confirm_place(QUESTION)
