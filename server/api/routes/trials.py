"""Placement-trial routes (issue 19): Table III of a benchmark, the runs, the trials of a run, one trial's log and
its key frames, and the questions a real cell's run asks its operator (the one write: their answers). The runner
stores trials through the service, in its own process."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, Request, Response

from labeling.vocabulary import Subset
from server.api.deps import BlobsDep, Limit, Offset, Reader, ReviewerUser, SessionDep, SessionRoute
from server.schemas.common import INT32_MAX, Page
from server.schemas.trials import (
    OperatorAnswerIn,
    OperatorQuestionOut,
    TrialDetailOut,
    TrialOut,
    TrialRunOut,
    TrialsTableOut,
)
from server.services import operator_questions as questions_svc
from server.services import trials_report as report_svc
from server.services import trials_views as svc
from server.services.trials_report_formats import to_json

router = APIRouter(prefix="/trials", tags=["trials"], route_class=SessionRoute)

Benchmark = Annotated[str, Query(min_length=1, max_length=128, description="A benchmark dataset's name.")]
Perception = Literal["truth", "fcn"]
Id = Annotated[int, Query(ge=1, le=INT32_MAX)]


@router.get("/report", response_model=TrialsTableOut)
def report(
    session: SessionDep,
    _: Reader,
    benchmark: Benchmark,
    perception: Annotated[
        Perception | None, Query(description="Default: the perception of the benchmark's newest run.")
    ] = None,
    model_id: Annotated[Id | None, Query(description="Only runs with this brand-name model.")] = None,
    seed: Annotated[int | None, Query(ge=0, le=INT32_MAX, description="Only runs with this seed.")] = None,
    real: Annotated[bool, Query(description="Runs on a real cell instead of the simulated one.")] = False,
) -> TrialsTableOut:
    """Table III: per subset (Clutter-N split into BN-UP / BN-DOWN) the baseline's and the active method's
    success rates of first attempts with 95% Wilson intervals, from the newest matching run of each method;
    ``null`` cells are the paper's ``-``. Retries are counted apart."""
    chosen = perception or report_svc.default_perception(session, benchmark)
    table = report_svc.trials_table(session, benchmark, perception=chosen, model_id=model_id, seed=seed, real=real)
    return TrialsTableOut.model_validate(to_json(table))


@router.get("/runs", response_model=list[TrialRunOut])
def list_runs(
    session: SessionDep, _: Reader, benchmark: Annotated[str | None, Query(min_length=1, max_length=128)] = None
) -> list[TrialRunOut]:
    """Every trial run (of ``benchmark``), newest first."""
    return svc.list_runs(session, benchmark)


@router.get("", response_model=Page[TrialOut])
def list_trials(
    session: SessionDep,
    _: Reader,
    offset: Offset = 0,
    limit: Limit = 100,
    run: Annotated[Id | None, Query(description="Only the trials of this run.")] = None,
    subset: Subset | None = None,
) -> Page[TrialOut]:
    """Trials by id, first attempts and retries alike (``retry`` tells them apart)."""
    rows, count = svc.list_trials(session, offset, limit, run, subset)
    return Page(data=rows, count=count)


@router.get("/questions", response_model=list[OperatorQuestionOut])
def list_questions(
    session: SessionDep, _: Reader, run: Annotated[Id | None, Query(description="Only this run's.")] = None
) -> list[OperatorQuestionOut]:
    """The questions a real cell's runs wait on (lay a scene out, confirm a place, a failed item still in the
    tote?), oldest first: answer them with ``POST /trials/questions/{id}/answer``."""
    return questions_svc.open_questions(session, run)


@router.post("/questions/{question_id}/answer", response_model=OperatorQuestionOut)
def answer_question(
    question_id: Annotated[int, Path(ge=1, le=INT32_MAX)],
    body: OperatorAnswerIn,
    session: SessionDep,
    user: ReviewerUser,
) -> OperatorQuestionOut:
    """Answer a question of a real cell's run (yes / no), as a reviewer or an admin: "the scene is laid out and the
    cell clear" lets the arms move. The run goes on; 409 if it was answered already."""
    out = questions_svc.answer(session, question_id, body.answer, user)
    session.commit()
    return out


@router.get("/{trial_id}", response_model=TrialDetailOut)
def get_trial(trial_id: int, session: SessionDep, _: Reader) -> TrialDetailOut:
    """One trial: outcomes, the state machine's transitions, sensor traces, timings and key-frame URLs."""
    return svc.trial_detail(session, trial_id)


@router.get("/{trial_id}/keyframes/{moment}", response_class=Response, responses={200: {"content": {"image/png": {}}}})
def get_keyframe(
    request: Request, trial_id: int, moment: str, session: SessionDep, blobs: BlobsDep, _: Reader
) -> Response:
    """A key frame (PNG) of the trial: ``perceive``, ``grasp``, ``lift``, ``place`` …"""
    data, digest = svc.keyframe(session, blobs, trial_id, moment)
    # content-addressed: the digest is a strong ETag
    headers = {"ETag": f'"{digest}"', "Cache-Control": "private, no-cache"}
    if request.headers.get("if-none-match") == headers["ETag"]:
        return Response(status_code=304, headers=headers)
    return Response(data, media_type="image/png", headers=headers)
