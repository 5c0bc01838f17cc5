"""Saving a view's changes (PATCH /views/{id}/labels), compare-and-set on review, reviewed work stays reviewed."""

from __future__ import annotations

import threading
from typing import Any

from sqlalchemy import event

from server.db.engine import Database
from tests.conftest import Api, Catalog
from tests.server.api.test_labels import RECT, make, tilted


def _set(api: Api, catalog: Catalog) -> dict[str, Any]:
    out: dict[str, Any] = api.get(f"/api/v1/views/{catalog.view_id}/labels").json()
    return out


def test_a_save_of_changes_answers_only_what_changed(annotator: Api, catalog: Catalog) -> None:
    kept = make(annotator, catalog).json()
    edited = make(annotator, catalog, kind="object").json()
    gone = make(annotator, catalog, kind="object").json()
    rev = _set(annotator, catalog)["labels_revision"]
    body = {
        "labels_revision": rev,
        "create": [{"kind": "barcode", "polygon": RECT}],
        "update": [{"id": edited["id"], "revision": 1, "polygon": tilted(20), "instance": 4}],
        "delete": [{"id": gone["id"], "revision": 1}],
    }
    answer = annotator.patch(f"/api/v1/views/{catalog.view_id}/labels", json=body)
    assert answer.status_code == 200, answer.text
    out = answer.json()
    assert out["labels_revision"] == rev + 1
    assert [lb["kind"] for lb in out["created"]] == ["barcode"]
    assert [(lb["id"], lb["revision"], lb["instance"]) for lb in out["updated"]] == [(edited["id"], 2, 4)]
    assert abs(out["updated"][0]["angle_deg"] - 20) < 1e-6
    assert out["deleted"] == [gone["id"]]
    now = {lb["id"]: lb for lb in _set(annotator, catalog)["data"]}
    assert set(now) == {kept["id"], edited["id"], out["created"][0]["id"]}
    assert now[kept["id"]]["revision"] == 1  # untouched


def test_a_stale_label_revision_or_a_bad_polygon_applies_nothing(annotator: Api, catalog: Catalog) -> None:
    label = make(annotator, catalog).json()
    rev = _set(annotator, catalog)["labels_revision"]
    stale = {
        "labels_revision": rev,
        "create": [{"kind": "object", "polygon": RECT}],
        "update": [{"id": label["id"], "revision": 7, "instance": 2}],
    }
    answer = annotator.patch(f"/api/v1/views/{catalog.view_id}/labels", json=stale)
    assert answer.status_code == 409 and "update[0].id" in answer.json()["detail"]
    assert answer.json()["current"]["labels_revision"] == rev
    bowtie = [[[10, 10], [50, 30], [50, 10], [10, 30]]]
    bad = {"labels_revision": rev, "create": [{"kind": "object", "polygon": RECT}], "update": [
        {"id": label["id"], "revision": 1, "polygon": bowtie}
    ]}  # fmt: skip
    answer = annotator.patch(f"/api/v1/views/{catalog.view_id}/labels", json=bad)
    assert answer.status_code == 422 and answer.json()["errors"][0]["field"].startswith("update[0].polygon")
    after = _set(annotator, catalog)
    assert after["labels_revision"] == rev and after["count"] == 1 and after["data"][0]["revision"] == 1
    old_view = {"labels_revision": rev - 1, "delete": [{"id": label["id"], "revision": 1}]}
    assert annotator.patch(f"/api/v1/views/{catalog.view_id}/labels", json=old_view).status_code == 409


def test_a_review_made_against_a_set_that_changed_since_is_refused(
    annotator: Api, reviewer: Api, catalog: Catalog
) -> None:
    draft = make(annotator, catalog).json()
    seen = draft["view_labels_revision"]
    # the annotator moves the draft after the reviewer looked
    annotator.patch(f"/api/v1/labels/{draft['id']}", json={"revision": 1, "polygon": tilted(60)})
    review = f"/api/v1/views/{catalog.view_id}/review"
    answer = reviewer.post(review, json={"status": "accepted", "labels_revision": seen})
    assert answer.status_code == 409 and answer.json()["current"]["labels_revision"] == seen + 1
    assert annotator.get(f"/api/v1/labels/{draft['id']}").json()["status"] == "draft"  # never saw it: not accepted
    assert annotator.get(f"/api/v1/views/{catalog.view_id}").json()["review_status"] == "unreviewed"
    assert reviewer.post(review, json={"status": "rejected", "labels_revision": seen}).status_code == 409
    fresh = _set(reviewer, catalog)["labels_revision"]
    assert reviewer.post(review, json={"status": "accepted", "labels_revision": fresh}).status_code == 200
    assert annotator.get(f"/api/v1/labels/{draft['id']}").json()["status"] == "accepted"


def test_an_annotators_edit_of_accepted_work_sends_it_back_to_review(
    annotator: Api, reviewer: Api, catalog: Catalog
) -> None:
    first = make(annotator, catalog).json()
    second = make(annotator, catalog, kind="object").json()
    rev = _set(reviewer, catalog)["labels_revision"]
    reviewer.post(f"/api/v1/views/{catalog.view_id}/review", json={"status": "accepted", "labels_revision": rev})
    view = f"/api/v1/views/{catalog.view_id}"
    assert annotator.get(view).json()["review_status"] == "accepted"
    # a reviewer's own edit keeps both reviewed
    kept = reviewer.patch(f"/api/v1/labels/{first['id']}", json={"revision": 2, "instance": 3}).json()
    assert kept["status"] == "accepted" and annotator.get(view).json()["review_status"] == "accepted"
    # an annotator's edit of what the label says: back to draft, the view back to review, in the history
    moved = annotator.patch(f"/api/v1/labels/{first['id']}", json={"revision": 3, "polygon": tilted(10)}).json()
    assert moved["status"] == "draft"
    assert annotator.get(view).json()["review_status"] == "unreviewed"
    history = annotator.get(f"/api/v1/labels/{first['id']}/history").json()
    assert set(history[-1]["changed"]) >= {"polygon", "status"} and history[-1]["author"] == "anna"
    # accepted again; then an annotator deletes an accepted label: the view goes back to review
    rev = _set(reviewer, catalog)["labels_revision"]
    reviewer.post(f"/api/v1/views/{catalog.view_id}/review", json={"status": "accepted", "labels_revision": rev})
    assert annotator.delete(f"/api/v1/labels/{second['id']}", params={"revision": 2}).status_code == 200
    assert annotator.get(view).json()["review_status"] == "unreviewed"


def test_two_deletions_of_one_label_record_one_history_entry(annotator: Api, annotator2: Api, catalog: Catalog) -> None:
    label = make(annotator, catalog).json()
    assert annotator.delete(f"/api/v1/labels/{label['id']}", params={"revision": 1}).status_code == 200
    assert annotator2.delete(f"/api/v1/labels/{label['id']}", params={"revision": 1}).status_code == 404
    history = annotator.get(f"/api/v1/labels/{label['id']}/history").json()
    assert [(h["revision"], h["action"]) for h in history] == [(1, "create"), (2, "delete")]


def test_an_autosave_of_one_label_costs_few_statements(
    annotator: Api, annotator2: Api, catalog: Catalog, database: Database
) -> None:
    """The editor's autosave is the load target's request: the token's lookup, the view's revision bump (which
    reads its size), the label with its author's name, the label's UPDATE … RETURNING and its history entry. On
    PostgreSQL the bump and the read are one statement, the update and the entry another, and all of it is one
    transaction (the lookup is not committed apart: one BEGIN, one COMMIT, one connection checkout)."""
    label = make(annotator2, catalog).json()
    url = f"/api/v1/views/{catalog.view_id}/labels"
    moved = {"id": label["id"], "revision": 1, "polygon": tilted(10)}
    first = annotator.patch(
        url, json={"labels_revision": _set(annotator, catalog)["labels_revision"], "update": [moved]}
    )
    assert first.status_code == 200, first.text  # and the token's first use is recorded: not counted below
    statements: list[str] = []
    begins: list[object] = []

    def ours() -> bool:  # the request's, not the in-process job worker's polling
        return threading.current_thread().name == "AnyIO worker thread"

    def on_execute(_conn: object, _cursor: object, statement: str, *_args: object) -> None:
        if ours() and not statement.lstrip().upper().startswith("BEGIN"):
            statements.append(statement.split()[0])

    def on_begin(conn: object) -> None:
        if ours():
            begins.append(conn)

    engines = {database.read_engine, database.write_engine}
    for engine in engines:
        event.listen(engine, "before_cursor_execute", on_execute)
        event.listen(engine, "begin", on_begin)
    try:
        moved = {"id": label["id"], "revision": 2, "polygon": tilted(20)}
        answer = annotator.patch(url, json={"labels_revision": first.json()["labels_revision"], "update": [moved]})
    finally:
        for engine in engines:
            event.remove(engine, "before_cursor_execute", on_execute)
            event.remove(engine, "begin", on_begin)
    assert answer.status_code == 200, answer.text
    (out,) = answer.json()["updated"]
    assert (out["revision"], out["author"]) == (3, "otto")  # the author's name came with the label
    assert abs(out["angle_deg"] - 20) < 1e-6
    if database.is_sqlite:
        assert statements == ["SELECT", "UPDATE", "SELECT", "UPDATE", "INSERT"]
        assert len(begins) == 2  # the lookup's transaction (the write lock) ends at once
    else:
        assert statements == ["SELECT", "WITH", "WITH"]
        assert len(begins) == 1
    history = annotator.get(f"/api/v1/labels/{label['id']}/history").json()
    assert [(h["revision"], h["action"], h["author"]) for h in history][-1] == (3, "update", "anna")
