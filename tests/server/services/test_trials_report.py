"""Table III from hand-made trials: rates of first attempts with Wilson intervals, ``-`` where a method was not
attempted or has no run, retries apart, the newest matching run per method, and the text / JSON / CSV shapes."""

from __future__ import annotations

import csv
import io

import pytest
from sqlalchemy.orm import Session

from labeling.vocabulary import Subset
from robot.trial_record import Method, Stage
from server.blobs import BlobStore
from server.db.engine import Database
from server.schemas.trials import TrialsTableOut
from server.services.errors import InvalidInput
from server.services.trials_report import (
    Rate,
    TrialsTable,
    default_perception,
    trials_table,
    wilson_interval,
)
from server.services.trials_report_formats import format_table, to_csv, to_json
from server.services.trials_store import open_run
from tests.server.services.test_trials_store import Bench, build_bench, make_record, store_all


@pytest.mark.parametrize(
    ("successes", "trials", "low", "high"),
    [
        (8, 10, 0.490, 0.943),
        (0, 10, 0.000, 0.278),
        (10, 10, 0.722, 1.000),
        (1, 2, 0.095, 0.905),
        (46, 50, 0.812, 0.968),
    ],
)
def test_wilson_interval_matches_known_values(successes: int, trials: int, low: float, high: float) -> None:
    got = wilson_interval(successes, trials)
    assert got == pytest.approx((low, high), abs=6e-4)


def test_wilson_interval_refuses_impossible_counts() -> None:
    for successes, trials in ((1, 0), (3, 2), (-1, 4)):
        with pytest.raises(ValueError, match="successes"):
            wilson_interval(successes, trials)


def fill(session: Session, blobs: BlobStore, bench: Bench, *, keyframes: bool = False) -> None:
    """An older baseline run (seed 1, all placed), the newer one the table reads (seed 2), and an active run
    (their trials with key frames when ``keyframes``).

    Newer baseline, first attempts: Single-1 pick 2/2, place 1/2; Duplicated-2 pick 1/2, place 1/2; Clutter-3
    BN-UP pick 1/1, place 0/1; BN-DOWN not attempted. Retries: the Single-1 failure is placed, the Duplicated-2
    one fails again. Active: Clutter-3 BN-UP 1/1 at every stage; BN-DOWN first pick 2/2, second 1/2, place 1/2.
    """
    single, duplicated = bench.of(Subset.single_1), bench.of(Subset.duplicated_2)
    (up,) = bench.of(Subset.clutter_3, "up")
    down = bench.of(Subset.clutter_3, "down")
    old = open_run(session, bench.name, Method.baseline, "truth", None, 1, None, None)
    store_all(session, blobs, old, [(o, make_record(o, Method.baseline, keyframes=keyframes)) for o in bench.objects])
    base = open_run(session, bench.name, Method.baseline, "truth", None, 2, None, None)
    b = Method.baseline
    store_all(
        session,
        blobs,
        base,
        [
            (single[0], make_record(single[0], b, [True, True], keyframes=keyframes)),
            (single[1], make_record(single[1], b, [True, False], keyframes=keyframes)),
            (duplicated[0], make_record(duplicated[0], b, [False, None], keyframes=keyframes)),
            (duplicated[1], make_record(duplicated[1], b, [True, True], keyframes=keyframes)),
            (up, make_record(up, b, [True, False], keyframes=keyframes)),
            *((o, make_record(o, b, keyframes=keyframes)) for o in down),  # brand down: the baseline cannot try
            (single[1], make_record(single[1], b, [True, True], retry=True, keyframes=keyframes)),
            (duplicated[0], make_record(duplicated[0], b, [True, False], retry=True, keyframes=keyframes)),
        ],
    )
    active = open_run(session, bench.name, Method.active, "truth", None, 2, None, None)
    a = Method.active
    store_all(
        session,
        blobs,
        active,
        [
            (up, make_record(up, a, [True, True, True], keyframes=keyframes)),
            (down[0], make_record(down[0], a, [True, True, True], keyframes=keyframes)),
            (down[1], make_record(down[1], a, [True, False, None], keyframes=keyframes)),
        ],
    )


def _counts(table: TrialsTable) -> dict[str, list[tuple[int, int] | None]]:
    out: dict[str, list[tuple[int, int] | None]] = {}
    for row in table.rows:
        if row.group:
            continue
        key = f"{row.subset.value}/{row.brand_facing.value}" if row.brand_facing else row.subset.value
        cells = [row.cells[(Method.baseline, s)] for s in (Stage.pick, Stage.place)]
        cells += [row.cells[(Method.active, s)] for s in (Stage.first_pick, Stage.second_pick, Stage.place)]
        out[key] = [(c.successes, c.trials) if c else None for c in cells]
    return out


@pytest.fixture
def table(database: Database, blobs: BlobStore) -> TrialsTable:
    with database.write_session() as session:
        fill(session, blobs, build_bench(session))
        return trials_table(session, "bench", perception="truth")


def test_the_table_counts_first_attempts_of_the_newest_runs(table: TrialsTable) -> None:
    assert _counts(table) == {
        "single-1": [(2, 2), (1, 2), None, None, None],
        "duplicated-2": [(1, 2), (1, 2), None, None, None],
        "multiple-2": [None] * 5,  # no objects, no trials
        "clutter-3/up": [(1, 1), (0, 1), (1, 1), (1, 1), (1, 1)],
        "clutter-3/down": [None, None, (2, 2), (1, 2), (1, 2)],  # baseline: not attempted
        "clutter-5/up": [None] * 5,
        "clutter-5/down": [None] * 5,
        "clutter-7/up": [None] * 5,
        "clutter-7/down": [None] * 5,
    }
    assert [r.label for r in table.rows] == [
        "Single-1",
        "Duplicated-2",
        "Multiple-2",
        "Clutter-3",
        "BN-UP",
        "BN-DOWN",
        "Clutter-5",
        "BN-UP",
        "BN-DOWN",
        "Clutter-7",
        "BN-UP",
        "BN-DOWN",
    ]
    clutter = table.rows[3]
    assert clutter.group and clutter.objects == 3 and all(c is None for c in clutter.cells.values())
    assert clutter.trials == {Method.baseline: 3, Method.active: 3}
    assert clutter.not_attempted == {Method.baseline: 2, Method.active: 0}
    assert [r.objects for r in table.rows[:3]] == [2, 2, 0]
    baseline, active = table.runs[Method.baseline], table.runs[Method.active]
    assert baseline is not None and baseline.seed == 2 and baseline.trials == 9
    assert active is not None and active.trials == 3


def test_retries_are_counted_apart(table: TrialsTable) -> None:
    counts = {
        (r.subset.value, r.brand_facing.value if r.brand_facing else None, r.method.value): (
            r.failed,
            r.retried,
            r.placed,
        )
        for r in table.retries
    }
    assert counts == {
        ("single-1", None, "baseline"): (1, 1, 1),
        ("duplicated-2", None, "baseline"): (1, 1, 0),
        ("clutter-3", "up", "baseline"): (1, 0, 0),
        ("clutter-3", "down", "baseline"): (0, 0, 0),
        ("clutter-3", "up", "active"): (0, 0, 0),
        ("clutter-3", "down", "active"): (1, 0, 0),
    }


def test_a_seed_or_perception_chooses_other_runs(database: Database, blobs: BlobStore) -> None:
    with database.write_session() as session:
        fill(session, blobs, build_bench(session))
        old = trials_table(session, "bench", perception="truth", seed=1)
        assert _counts(old)["single-1"][:2] == [(2, 2), (2, 2)]
        assert old.runs[Method.active] is None
        assert all(c is None for c in _counts(old)["clutter-3/down"][2:])  # no active run with seed 1
        fcn = trials_table(session, "bench", perception="fcn")
        assert fcn.runs == {Method.baseline: None, Method.active: None}
        assert all(v == [None] * 5 for v in _counts(fcn).values())
        assert default_perception(session, "bench") == "truth"
        with pytest.raises(InvalidInput) as wrong:
            trials_table(session, "bench", perception="eyes")
        assert wrong.value.field == "perception"
        with pytest.raises(InvalidInput) as absent:
            trials_table(session, "nope", perception="truth")
        assert absent.value.field == "benchmark"


def test_the_text_table_is_laid_out_like_the_papers(table: TrialsTable) -> None:
    text = format_table(table)
    lines = text.splitlines()
    header = next(line for line in lines if "Trials" in line)
    for title in ("Pick Succ.", "Place Succ.", "First Pick Succ.", "Second Pick Succ."):
        assert title in header
    single = next(line for line in lines if line.startswith("Single-1"))
    # 2 of 2: 1.00 [0.34, 1.00]; 1 of 2: 0.50 [0.09, 0.91]; active: -
    assert single.split() == ["Single-1", "2", "1.00", "[0.34,", "1.00]", "0.50", "[0.09,", "0.91]", "-", "-", "-"]
    columns = [header.index(t) for t in ("Pick Succ.", "First Pick Succ.")]
    assert single.index("1.00") == columns[0] and single.index(" -") + 1 == columns[1]
    down = next(line for line in lines if line.startswith("  BN-DOWN"))
    assert down.split()[:4] == ["BN-DOWN", "2", "-", "-"] and "1.00 [0.34, 1.00]" in down
    assert any(line.startswith("Clutter-3") and line.split() == ["Clutter-3", "3"] for line in lines)
    retries = lines[lines.index(next(line for line in lines if line.startswith("Retries"))) + 1 :]
    assert any("Single-1" in line and "1 failed" in line and "1 placed" in line for line in retries)
    assert "Multiple-2" not in "\n".join(retries)


def test_json_and_csv_shapes(table: TrialsTable) -> None:
    data = to_json(table)
    TrialsTableOut.model_validate(data)  # the API's schema
    assert [c["title"] for c in data["columns"]] == [
        "Pick Succ.",
        "Place Succ.",
        "First Pick Succ.",
        "Second Pick Succ.",
        "Place Succ.",
    ]
    single = data["rows"][0]
    assert single["cells"]["baseline"]["place"] == pytest.approx(
        {"successes": 1, "trials": 2, "rate": 0.5, "low": 0.0945, "high": 0.9055}, abs=1e-4
    )
    assert single["cells"]["active"] == {"first_pick": None, "second_pick": None, "place": None}
    assert data["runs"]["baseline"]["seed"] == 2 and data["confidence"] == 0.95
    rows = list(csv.DictReader(io.StringIO(to_csv(table))))
    assert len(rows) == 12 and len(rows[0]) == 5 + 2 + 5 * 5
    assert [r["row"] for r in rows[3:6]] == ["Clutter-3", "BN-UP", "BN-DOWN"]
    down = rows[5]
    assert down["brand_facing"] == "down" and down["baseline_pick_rate"] == "" and down["objects"] == "2"
    assert (down["active_second_pick_successes"], down["active_second_pick_trials"]) == ("1", "2")
    assert down["active_place_rate"] == "0.5000" and down["active_place_low"] == "0.0945"


def test_rate_is_successes_over_trials() -> None:
    assert Rate(3, 4).rate == 0.75 and Rate(0, 3).interval[0] == 0.0


def test_a_run_not_yet_done_says_which_rows_are_incomplete(database: Database, blobs: BlobStore) -> None:
    with database.write_session() as session:
        bench = build_bench(session)
        run = open_run(session, "bench", Method.baseline, "truth", None, 0, None, None)
        first = bench.of(Subset.single_1)[0]
        store_all(session, blobs, run, [(first, make_record(first, Method.baseline, [True, False]))])
        table = trials_table(session, "bench", perception="truth")
    single = table.rows[0]
    assert single.objects == 2 and single.trials[Method.baseline] == 1
    assert single.cells[(Method.baseline, Stage.place)] == Rate(0, 1)
    text = format_table(table)
    assert f"baseline run {run.id}: 1 of 2 Single-1 trial(s) stored" in text
    assert "Duplicated-2 trial(s)" not in text  # not begun: its cells say '-' already


def test_a_real_cells_runs_have_a_table_of_their_own(database: Database, blobs: BlobStore) -> None:
    """A real cell's run (newer than the simulated ones) never takes a simulated run's place in Table III."""
    with database.write_session() as session:
        bench = build_bench(session)
        fill(session, blobs, bench)
        real_run = open_run(session, "bench", "baseline", "truth", None, 77, {"name": "cell", "real": True}, None)
        obj = bench.of(Subset.single_1)[0]
        store_all(session, blobs, real_run, [(obj, make_record(obj, Method.baseline, (True, False)))])
        simulated = trials_table(session, "bench", perception="truth")
        real = trials_table(session, "bench", perception="truth", real=True)
    sim_run = simulated.runs[Method.baseline]
    assert sim_run is not None and sim_run.id != real_run.id
    chosen = real.runs[Method.baseline]
    assert chosen is not None and chosen.id == real_run.id
    assert real.runs[Method.active] is None
    single = next(r for r in real.rows if r.label == "Single-1")
    place = single.cells[(Method.baseline, Stage.place)]
    assert place is not None and (place.successes, place.trials) == (0, 1)
