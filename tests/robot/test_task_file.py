"""APC-style task files: parsing and its every refusal, matching the work order to a scene, the location report."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest

from robot.cell_spec import default_cell
from robot.task_file import (
    OrderLine,
    TaskFileError,
    TaskOrder,
    load_task,
    location_report,
    parse_task,
    resolve,
    write_report,
)

BINS = [b.name for b in default_cell().shelf.bins]  # A1 … B3
TASK: dict[str, Any] = {
    "version": 1,
    "tote": {"benchmark": "bench", "scene": "clutter-7-0003"},
    "work_order": [{"item": "cocoa-box", "bin": "A1"}, {"item": 3, "bin": "B2"}],
}
# a Clutter-5-like scene with two copies of one product (instances 0 and 4)
SCENE = [(0, "cocoa-box"), (1, "tea-tin"), (2, "soap"), (3, "tea-tin"), (4, "cocoa-box")]


def task(**changes: Any) -> dict[str, Any]:
    """The example task with top-level keys replaced (None: removed)."""
    data = copy.deepcopy(TASK)
    for key, value in changes.items():
        if value is None:
            data.pop(key)
        else:
            data[key] = value
    return data


def test_the_example_task_parses() -> None:
    order = parse_task(TASK, BINS)
    assert order == TaskOrder("bench", "clutter-7-0003", (OrderLine("cocoa-box", "A1"), OrderLine(3, "B2")))
    assert parse_task(order.as_json(), BINS) == order


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (task(version=2), "version: expected 1, got 2"),
        (task(version="1"), "version: expected 1, got '1'"),
        (task(version=True), "version: expected 1, got True"),
        (task(version=None), "version: missing"),
        (task(priority=3), r"priority: unknown key \(expected: version, tote, work_order\)"),
        (task(tote={"benchmark": "bench", "scene": "s", "shelf": "x"}), "tote.shelf: unknown key"),
        (task(tote={"benchmark": "bench"}), "tote.scene: missing"),
        (task(tote={"benchmark": "", "scene": "s"}), "tote.benchmark: a non-empty name"),
        (task(tote={"benchmark": "bench", "scene": 7}), "tote.scene: a non-empty name"),
        (task(tote={"items": [{"product": "cocoa-box"}]}), "tote.items: a tote given by its items is not supported"),
        (task(tote=["bench"]), "tote: expected a JSON object, got list"),
        (task(work_order={"item": 3, "bin": "A1"}), "work_order: expected a JSON array, got dict"),
        (task(work_order=[]), r"work_order: empty"),
        (task(work_order=[{"item": 1, "bin": "A1"}, "soap"]), r"work_order\[1\]: expected a JSON object, got str"),
        (task(work_order=[{"item": 1, "bin": "A1", "qty": 2}]), r"work_order\[0\]\.qty: unknown key"),
        (task(work_order=[{"bin": "A1"}]), r"work_order\[0\]\.item: missing"),
        (task(work_order=[{"item": 1.5, "bin": "A1"}]), r"work_order\[0\]\.item: a product slug or an instance"),
        (task(work_order=[{"item": True, "bin": "A1"}]), r"work_order\[0\]\.item: a product slug or an instance"),
        (task(work_order=[{"item": -1, "bin": "A1"}]), r"work_order\[0\]\.item: an instance number is ≥ 0"),
        (task(work_order=[{"item": "Cocoa Box", "bin": "A1"}]), r"work_order\[0\]\.item: 'Cocoa Box' is not a prod"),
        (
            task(work_order=[{"item": 0, "bin": "A1"}, {"item": 1, "bin": "A2"}, {"item": 2, "bin": "C9"}]),
            r"work_order\[2\]\.bin: 'C9' is not a bin of the cell \(bins: A1, A2, A3, B1, B2, B3\)",
        ),
        (task(work_order=[{"item": 0, "bin": "tote"}]), r"work_order\[0\]\.bin: 'tote' is not a bin"),
        (
            task(work_order=[{"item": "soap", "bin": "A1"}, {"item": "soap", "bin": "B1"}]),
            r"work_order\[1\]\.item: 'soap' is ordered twice \(also work_order\[0\]\)",
        ),
        (
            task(work_order=[{"item": 2, "bin": "A1"}, {"item": 1, "bin": "A1"}, {"item": 2, "bin": "A1"}]),
            r"work_order\[2\]\.item: 2 is ordered twice \(also work_order\[0\]\)",
        ),
        ([TASK], r"\(top level\): expected a JSON object, got list"),
    ],
)
def test_bad_task_files_are_refused_naming_the_json_path(data: Any, message: str) -> None:
    with pytest.raises(TaskFileError, match=message):
        parse_task(data, BINS)


def test_the_bins_must_be_names() -> None:
    with pytest.raises(ValueError, match="bins: a non-empty sequence"):
        parse_task(TASK, "A1")
    with pytest.raises(ValueError, match="bins: a non-empty sequence"):
        parse_task(TASK, [])


def test_load_task_reads_a_file_and_prefixes_errors_with_its_path(tmp_path: Path) -> None:
    good = tmp_path / "task.json"
    good.write_text(json.dumps(TASK, indent=2), encoding="utf-8")
    assert load_task(good, BINS) == parse_task(TASK, BINS)
    bad_bin = tmp_path / "bad.json"
    bad_bin.write_text(json.dumps(task(work_order=[{"item": 3, "bin": "C9"}])), encoding="utf-8")
    with pytest.raises(TaskFileError, match=rf"^{bad_bin}: work_order\[0\]\.bin: 'C9'"):
        load_task(bad_bin, BINS)


def test_invalid_json_names_the_line_and_column(tmp_path: Path) -> None:
    path = tmp_path / "task.json"
    # a trailing comma after the second line's object: line 4, column 1 is where the parser gives up
    path.write_text('{"version": 1,\n "tote": {"benchmark": "b", "scene": "s"},\n "work_order": [],\n}\n')
    with pytest.raises(TaskFileError, match=rf"^{path}: invalid JSON at line 4, column 1: "):
        load_task(path, BINS)
    path.write_text('{"version": 1, "version": 2}')
    with pytest.raises(TaskFileError, match="key 'version' given twice"):
        load_task(path, BINS)
    path.write_bytes(b'{"version": 1, "tote": "\xff"}')
    with pytest.raises(TaskFileError, match="not UTF-8"):
        load_task(path, BINS)
    with pytest.raises(TaskFileError, match="cannot read the task file"):
        load_task(tmp_path / "missing.json", BINS)


def test_resolve_matches_slugs_to_every_instance_and_numbers_to_one() -> None:
    order = parse_task(task(work_order=[{"item": "cocoa-box", "bin": "A1"}, {"item": 3, "bin": "B2"}]), BINS)
    assert resolve(order, SCENE) == [(0, "A1"), (4, "A1"), (3, "B2")]


def test_resolve_refuses_items_not_in_the_scene() -> None:
    absent = parse_task(task(work_order=[{"item": 1, "bin": "A1"}, {"item": "shampoo", "bin": "A2"}]), BINS)
    with pytest.raises(
        TaskFileError,
        match=r"work_order\[1\]\.item: 'shampoo' is not in scene clutter-7-0003 \(its products: cocoa-box, soap, "
        r"tea-tin\)",
    ):
        resolve(absent, SCENE)
    number = parse_task(task(work_order=[{"item": 9, "bin": "A1"}]), BINS)
    with pytest.raises(TaskFileError, match=r"work_order\[0\]\.item: instance 9 is not in scene .*0 cocoa-box, 1 tea"):
        resolve(number, SCENE)
    quoted = parse_task(task(work_order=[{"item": "3", "bin": "A1"}]), BINS)
    with pytest.raises(TaskFileError, match="written without quotes"):
        resolve(quoted, SCENE)


def test_resolve_refuses_an_instance_ordered_by_slug_and_number() -> None:
    both = parse_task(task(work_order=[{"item": "tea-tin", "bin": "A1"}, {"item": 3, "bin": "B2"}]), BINS)
    with pytest.raises(
        TaskFileError, match=r"work_order\[1\]\.item: instance 3 \(tea-tin\) is already ordered by work_order\[0\]"
    ):
        resolve(both, SCENE)
    with pytest.raises(ValueError, match=r"scene_objects\[1\]: instance 0 is listed twice"):
        resolve(parse_task(TASK, BINS), [(0, "soap"), (0, "tea-tin")])


def test_the_location_report_lists_every_bin_and_place() -> None:
    final = {4: ("cocoa-box", "A1"), 0: ("cocoa-box", "A1"), 3: ("tea-tin", "tote"), 1: ("tea-tin", "floor")}
    final[2] = ("soap", "uncluttered")
    report = location_report(final, BINS)
    assert report["bins"] == [
        {"bin_id": "A1", "contents": ["cocoa-box", "cocoa-box"]},
        *({"bin_id": name, "contents": []} for name in BINS[1:]),
    ]
    assert report["tote"] == {"contents": ["tea-tin"]}
    assert report["uncluttered"] == {"contents": ["soap"]}
    assert report["elsewhere"] == {"contents": ["tea-tin"]}
    assert report["instances"] == {"0": "A1", "1": "floor", "2": "uncluttered", "3": "tote", "4": "A1"}


def test_the_location_report_refuses_unknown_places() -> None:
    with pytest.raises(ValueError, match=r"final\[3\]: where 'C9' is neither a bin \(bins: A1, .*B3\) nor one of"):
        location_report({3: ("soap", "C9")}, BINS)
    with pytest.raises(ValueError, match=r"final\[3\]: a \(product slug, where\) pair"):
        location_report({3: ("soap",)}, BINS)  # type: ignore[dict-item]


def test_round_trip_task_file_to_report(tmp_path: Path) -> None:
    task_path = tmp_path / "task.json"
    write_report(task_path, parse_task(TASK, BINS).as_json())  # any JSON object: here the task itself
    order = load_task(task_path, BINS)
    assert order == parse_task(TASK, BINS)
    targets = resolve(order, SCENE)
    # the runner's outcome: instance 4 fell, the others arrived; the unordered ones stayed in the tote
    ordered = dict(targets)
    final = {i: (slug, "floor" if i == 4 else ordered.get(i, "tote")) for i, slug in SCENE}
    report = location_report(final, BINS)
    out = tmp_path / "report.json"
    write_report(out, report)
    assert json.loads(out.read_text(encoding="utf-8")) == report
    assert report["instances"] == {"0": "A1", "1": "tote", "2": "tote", "3": "B2", "4": "floor"}
    assert report["bins"][BINS.index("B2")] == {"bin_id": "B2", "contents": ["tea-tin"]}
    # rewritten in place: the new report replaces the old, and no temporary file is left beside it
    write_report(out, location_report({}, BINS))
    assert json.loads(out.read_text(encoding="utf-8"))["instances"] == {}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json", "task.json"]


def test_a_failed_write_keeps_the_old_report(tmp_path: Path) -> None:
    out = tmp_path / "report.json"
    write_report(out, {"instances": {"1": "A1"}})
    with pytest.raises(TypeError):
        write_report(out, {"instances": {1: object()}})
    with pytest.raises(ValueError):
        write_report(out, {"x": float("nan")})
    assert json.loads(out.read_text(encoding="utf-8")) == {"instances": {"1": "A1"}}
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]
