"""Placement-trial schemas (issue 19): runs, trials with their logs, and Table III as the API serves it.

Times are seconds (``t_s`` since the trial began, simulated or wall on a real cell; ``seconds`` wall-clock per
state); ``final_T_world_obj`` is a 4 × 4 transform in mm in the cell's world frame. A Table III cell is ``null``
where the paper prints ``-``: the method was not attempted on that row's objects, or no run exists.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, StrictBool

from labeling.vocabulary import BrandFacing, Subset
from robot.trial_record import Method

# where a trial's key frame is served: the keyframes of TrialDetailOut point here
KEYFRAME_URL = "/api/v1/trials/{trial_id}/keyframes/{moment}"


class TrialRunOut(BaseModel):
    """One run: ``trials`` stored so far (first attempts and retries); ``finished_at`` null while it runs or
    when it was stopped (a re-run with the same parameters resumes it)."""

    id: int
    dataset_id: int
    benchmark: str
    method: Method
    perception: str
    model_id: int | None
    seed: int
    cell: dict[str, Any] | None
    created_at: datetime
    finished_at: datetime | None
    trials: int


class TrialOut(BaseModel):
    """One trial of a run; ``outcomes`` by stage: true, false or null (not reached / not attempted)."""

    id: int
    run_id: int
    method: Method
    scene_id: int
    scene: str
    instance: int
    product_id: int
    product: str
    subset: Subset
    brand_facing: BrandFacing
    bin: str
    retry: bool
    attempted: bool
    outcomes: dict[str, bool | None]
    succeeded: bool
    final_place: str | None
    failure: str | None
    sim_seconds: float
    seed: int
    created_at: datetime


class TransitionOut(BaseModel):
    t_s: float
    source: str
    target: str
    reason: str


class KeyframeOut(BaseModel):
    moment: str
    digest: str
    url: str


class TrialDetailOut(TrialOut):
    """A trial with its state log, sensor traces (rows, first column the time in s), wall seconds per state,
    final pose and key frames (in the order perceive, grasp, lift, place, then any other)."""

    perception: str
    transitions: list[TransitionOut]
    traces: dict[str, list[list[float]]]
    seconds: dict[str, float]
    final_T_world_obj: list[list[float]] | None
    keyframes: list[KeyframeOut]


class RateOut(BaseModel):
    """``successes`` of ``trials`` first attempts; ``low``–``high`` its 95% Wilson score interval."""

    successes: int
    trials: int
    rate: float
    low: float
    high: float


class ColumnOut(BaseModel):
    method: Method
    stage: str
    title: str


class RowOut(BaseModel):
    """A row of Table III: a subset (``brand_facing`` null) or its BN-UP / BN-DOWN part; a ``group`` row (Clutter-N
    above its two parts) carries counts only. ``objects``: the benchmark's objects in the row; ``trials`` and
    ``not_attempted`` per method: first attempts stored, and those the method could not try."""

    label: str
    subset: Subset
    brand_facing: BrandFacing | None
    group: bool
    objects: int
    trials: dict[str, int]
    not_attempted: dict[str, int]
    cells: dict[str, dict[str, RateOut | None]]


class RetryOut(BaseModel):
    """Per row and method: first attempts that failed, how many of those were retried, how many a retry placed."""

    label: str
    subset: Subset
    brand_facing: BrandFacing | None
    method: Method
    failed: int
    retried: int
    placed: int


class TrialsTableOut(BaseModel):
    """Table III of one benchmark: the newest run per method matching ``perception`` (and ``model_id``,
    ``seed`` where given), its rows in the paper's order, and the retries apart."""

    benchmark: str
    perception: str
    model_id: int | None
    seed: int | None
    confidence: float
    runs: dict[str, TrialRunOut | None]
    columns: list[ColumnOut]
    rows: list[RowOut]
    retries: list[RetryOut]


class OperatorQuestionOut(BaseModel):
    """A question of a real cell's run to its operator: ``kind`` "lay_out", "place" or "in_tote", ``text`` in
    words; ``answer`` null while it waits."""

    id: int
    run_id: int
    kind: str
    scene: str
    instance: int | None
    text: str
    created_at: datetime
    answer: bool | None
    answered_at: datetime | None
    answered_by_id: int | None


class OperatorAnswerIn(BaseModel):
    """The operator's answer: yes (true) or no (false)."""

    model_config = ConfigDict(extra="forbid")

    answer: StrictBool
