"""Running the placement trials on a real cell through the service (:mod:`tests.robot.real_rig`'s fakes at the
hardware's protocol boundaries): each trial stored as it ends, a run the operator stops keeps what it finished and
a re-run continues with exactly one trial per object, the operator laying out only what is left."""

from __future__ import annotations

from typing import Any

import pytest
from sqlalchemy import select

from robot.cell_scene import CellObject
from robot.cell_spec import default_cell
from robot.operator import OperatorStopped
from robot.perception import GroundTruthPerceiver, Perceiver
from robot.trial_record import Method
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Scene, Trial, TrialRun
from server.services.errors import InvalidInput
from server.services.robot_cell import scene_cell_objects
from server.services.trials_real import RealHardware, run_real_trials
from server.services.trials_run import TrialsRequest
from tests.robot.real_rig import Rig, ScriptedOperator, real_rig
from tests.server.trial_bench import trial_bench

pytestmark = pytest.mark.sqlite_only  # the store's own tests cover PostgreSQL; these drive the cell


def _scenes(database: Database, blobs: BlobStore) -> dict[str, list[CellObject]]:
    with database.read_session() as session:
        names = session.scalars(select(Scene.name)).all()
        return {n: scene_cell_objects(session, blobs, "simbench", n) for n in names}


def _run(database: Database, blobs: BlobStore, rig: Rig, answers: list[str]) -> tuple[Any, ScriptedOperator]:
    operator = ScriptedOperator(rig.tote, answers, _scenes(database, blobs))

    def perceiver_for(slugs: Any) -> Perceiver:
        return GroundTruthPerceiver(rig.tote.ground_truth, dict(slugs))

    hardware = RealHardware(rig.cell, rig.cameras, lambda: None)
    request = TrialsRequest("simbench", Method.baseline, keyframes=False)
    report = run_real_trials(
        database, blobs, request, None, default_cell(), hardware, operator, perceiver_for=perceiver_for
    )
    return report, operator


def _trials(database: Database) -> list[tuple[str, int, bool, dict[str, Any], bool]]:
    with database.read_session() as session:
        rows = session.execute(
            select(Scene.name, Trial.instance, Trial.retry, Trial.outcomes, Trial.attempted)
            .join(Scene, Scene.id == Trial.scene_id)
            .order_by(Scene.name, Trial.instance, Trial.retry)
        ).all()
    return [(s, i, r, dict(o), a) for s, i, r, o, a in rows]


def test_a_stopped_real_run_keeps_its_trials_and_continues_with_what_is_left(
    request: pytest.FixtureRequest, database: Database, blobs: BlobStore
) -> None:
    with database.write_session() as session:
        trial_bench(session, blobs)
    with real_rig(request.node.nodeid, 120.0) as rig:
        # clutter-3-000 first (name order): laid out, its brand-up box placed; then no answer at single-1-000
        with pytest.raises(OperatorStopped):
            _run(database, blobs, rig, ["y", "y"])
        first = _trials(database)
        assert [(s, i, a) for s, i, r, o, a in first] == [("clutter-3-000", 1, True), ("clutter-3-000", 2, False)]
        assert first[0][3] == {"pick": True, "place": True}
        report, operator = _run(database, blobs, rig, ["y", "y"])
    assert (report.ran, report.skipped, report.placed) == (1, 2, 1)
    laid = [line for line in operator.said if line.startswith("Lay out")]
    assert len(laid) == 1 and "single-1-000" in laid[0]  # only the scene left was laid out
    trials = _trials(database)
    firsts = [(s, i) for s, i, r, *_ in trials if not r]
    assert firsts == [("clutter-3-000", 1), ("clutter-3-000", 2), ("single-1-000", 1)]
    with database.read_session() as session:
        run = session.scalars(select(TrialRun)).one()
        assert run.finished_at is not None and run.cell == {"name": "paper", "real": True}


def test_a_failed_item_left_unretried_by_a_stop_is_retried_by_the_re_run(
    request: pytest.FixtureRequest, database: Database, blobs: BlobStore
) -> None:
    with database.write_session() as session:
        trial_bench(session, blobs)
    with real_rig(request.node.nodeid, None) as rig:  # the fingers close on nothing: every grasp fails
        # clutter-3-000 laid out whole (the brand-down box the baseline does not try is part of the clutter), its
        # brand-up box fails, and the operator gives no answer to "still in the tote?"
        with pytest.raises(OperatorStopped):
            _, operator = _run(database, blobs, rig, ["y"])
        first = _trials(database)
        assert [(s, i, r, a) for s, i, r, o, a in first] == [
            ("clutter-3-000", 1, False, True), ("clutter-3-000", 2, False, False)
        ]  # fmt: skip
        report, operator = _run(database, blobs, rig, ["y", "y", "y", "n"])
        third, idle = _run(database, blobs, rig, [])  # all done, the declined retry included: nothing is asked
    assert (third.ran, third.retried) == (0, 0) and idle.asked == []
    laid = [line for line in operator.said if line.startswith("Lay out")]
    assert "demo-juno (object 1), demo-iris (object 2)" in laid[0] and "single-1-000" in laid[1]
    assert (report.ran, report.retried) == (1, 1)
    trials = _trials(database)
    assert [(s, i, r, a) for s, i, r, o, a in trials] == [
        ("clutter-3-000", 1, False, True),
        ("clutter-3-000", 1, True, True),
        ("clutter-3-000", 2, False, False),
        ("single-1-000", 1, False, True),
        ("single-1-000", 1, True, False),  # the retry the operator declined: stored, never asked again
    ]


def test_a_real_run_without_a_perceiver_needs_the_fcn(
    request: pytest.FixtureRequest, database: Database, blobs: BlobStore
) -> None:
    with database.write_session() as session:
        trial_bench(session, blobs)
    with real_rig(request.node.nodeid, None) as rig:
        hardware = RealHardware(rig.cell, rig.cameras, lambda: None)
        operator = ScriptedOperator(rig.tote, [], {})
        with pytest.raises(InvalidInput) as err:
            run_real_trials(
                database, blobs, TrialsRequest("simbench", Method.baseline), None, default_cell(), hardware, operator
            )
    assert err.value.field == "perception"
    assert _trials(database) == []
