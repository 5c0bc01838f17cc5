"""Trials API: Table III as JSON, the trials of a run page by page, one trial's log with key-frame URLs that serve
the PNGs; every route needs a login and names what is wrong in a request."""

from __future__ import annotations

from typing import Any

import pytest

from labeling.vocabulary import Subset
from robot.trial_record import Method
from server.blobs import BlobStore
from server.db.engine import Database
from server.services.trials_store import finish_run, open_run
from tests.conftest import Api
from tests.server.services.test_trials_report import fill
from tests.server.services.test_trials_store import build_bench, make_record, png, store_all


@pytest.fixture
def runs(database: Database, blobs: BlobStore) -> dict[str, int]:
    """The report tests' runs on the small benchmark, and a fcn run with key frames on another benchmark."""
    with database.write_session() as session:
        fill(session, blobs, build_bench(session))
        other = build_bench(session, "other")
        run = open_run(session, "other", "active", "fcn", None, 9, {"name": "paper"}, None)
        obj = other.of(Subset.clutter_3, "down")[1]
        (trial,) = store_all(
            session, blobs, run, [(obj, make_record(obj, Method.active, perception="fcn", keyframes=True))]
        )
        finish_run(session, run.id)
        session.commit()
        return {"fcn_run": run.id, "fcn_trial": trial.id}


def test_every_trials_route_needs_a_login(anonymous: Api, runs: dict[str, int]) -> None:
    for url in (
        "/api/v1/trials/report?benchmark=bench",
        "/api/v1/trials/runs",
        f"/api/v1/trials?run={runs['fcn_run']}",
        f"/api/v1/trials/{runs['fcn_trial']}",
        f"/api/v1/trials/{runs['fcn_trial']}/keyframes/place",
    ):
        answer = anonymous.get(url)
        assert answer.status_code == 401, url


def test_the_report_is_table_iii_as_json(annotator: Api, runs: dict[str, int]) -> None:
    answer = annotator.get("/api/v1/trials/report", params={"benchmark": "bench", "perception": "truth"})
    assert answer.status_code == 200, answer.text
    table: dict[str, Any] = answer.json()
    assert table["benchmark"] == "bench" and table["perception"] == "truth" and table["confidence"] == 0.95
    assert [r["label"] for r in table["rows"]][:6] == [
        "Single-1",
        "Duplicated-2",
        "Multiple-2",
        "Clutter-3",
        "BN-UP",
        "BN-DOWN",
    ]
    down = table["rows"][5]
    assert down["cells"]["baseline"] == {"pick": None, "place": None}
    assert down["cells"]["active"]["place"]["successes"] == 1 and down["cells"]["active"]["place"]["trials"] == 2
    assert table["runs"]["baseline"]["seed"] == 2
    # no perception given: the newest run's ("other" has one fcn run)
    other = annotator.get("/api/v1/trials/report", params={"benchmark": "other"}).json()
    assert other["perception"] == "fcn" and other["runs"]["active"]["id"] == runs["fcn_run"]
    assert other["runs"]["baseline"] is None


def test_report_errors_name_the_field(annotator: Api, runs: dict[str, int]) -> None:
    missing = annotator.get("/api/v1/trials/report", params={"benchmark": "nope"})
    assert missing.status_code == 422 and missing.json()["errors"][0]["field"] == "benchmark"
    perception = annotator.get("/api/v1/trials/report", params={"benchmark": "bench", "perception": "eyes"})
    assert perception.status_code == 422 and "perception" in perception.json()["errors"][0]["field"]
    seed = annotator.get("/api/v1/trials/report", params={"benchmark": "bench", "seed": 2**40})
    assert seed.status_code == 422 and "seed" in seed.json()["errors"][0]["field"]
    assert annotator.get("/api/v1/trials/report").status_code == 422


def test_runs_and_the_trials_of_a_run_page_by_page(annotator: Api, runs: dict[str, int]) -> None:
    listed = annotator.get("/api/v1/trials/runs", params={"benchmark": "bench"}).json()
    assert [(r["method"], r["seed"], r["trials"]) for r in listed] == [
        ("active", 2, 3),
        ("baseline", 2, 9),
        ("baseline", 1, 7),
    ]
    baseline = listed[1]["id"]
    first = annotator.get("/api/v1/trials", params={"run": baseline, "limit": 4}).json()
    rest = annotator.get("/api/v1/trials", params={"run": baseline, "limit": 4, "offset": 4}).json()
    assert first["count"] == rest["count"] == 9 and len(first["data"]) == 4 and len(rest["data"]) == 4
    ids = [t["id"] for t in first["data"] + rest["data"]]
    assert ids == sorted(ids) and len(set(ids)) == 8
    trial = first["data"][0]
    assert set(trial) >= {"scene", "instance", "product", "subset", "brand_facing", "outcomes", "retry", "succeeded"}
    assert trial["method"] == "baseline" and trial["outcomes"] == {"pick": True, "place": True}
    retries = [t for t in first["data"] + rest["data"] if t["retry"]]
    assert len(retries) == 1  # the 9th, the second retry, is on no page yet
    clutter = annotator.get("/api/v1/trials", params={"run": baseline, "subset": "clutter-3"}).json()
    assert clutter["count"] == 3 and {t["subset"] for t in clutter["data"]} == {"clutter-3"}
    assert annotator.get("/api/v1/trials", params={"run": 99999}).status_code == 404
    assert annotator.get("/api/v1/trials", params={"subset": "clutter-9"}).status_code == 422


def test_a_trials_detail_has_its_log_and_keyframes_that_load(annotator: Api, runs: dict[str, int]) -> None:
    detail = annotator.get(f"/api/v1/trials/{runs['fcn_trial']}").json()
    assert detail["perception"] == "fcn" and detail["method"] == "active"
    assert detail["outcomes"] == {"first_pick": True, "second_pick": True, "place": True}
    assert [t["target"] for t in detail["transitions"]] == ["plan", "pick", "place"]
    assert detail["transitions"][2]["reason"] == "held" and detail["traces"]["gripper"][1] == [1.0, 1.0]
    assert detail["final_T_world_obj"][0][3] == 400 and detail["seconds"]["pick"] == 0.2
    assert [k["moment"] for k in detail["keyframes"]] == ["perceive", "lift", "place"]
    image = annotator.get(detail["keyframes"][2]["url"])
    assert image.status_code == 200 and image.headers["content-type"] == "image/png"
    assert image.content == png((0, 0, 200))
    etag = image.headers["etag"]
    assert (
        annotator.get(detail["keyframes"][2]["url"], headers={**annotator.headers, "If-None-Match": etag}).status_code
        == 304
    )
    missing = annotator.get(f"/api/v1/trials/{runs['fcn_trial']}/keyframes/grasp")
    assert missing.status_code == 404 and "grasp" in missing.json()["detail"]
    assert annotator.get("/api/v1/trials/99999").status_code == 404


def test_the_operators_questions_are_listed_and_answered_once(
    reviewer: Api, annotator: Api, anonymous: Api, database: Database, blobs: BlobStore
) -> None:
    from server.services.operator_questions import ask

    with database.write_session() as session:
        build_bench(session)
        run = open_run(session, "bench", "baseline", "fcn", None, 100, {"name": "cell", "real": True}, None)
        qid = ask(session, run.id, "place", "single-1-000", 1, "Is demo-iris in bin A1, brand out?").id
        session.commit()
    assert anonymous.get("/api/v1/trials/questions").status_code == 401
    assert anonymous.post(f"/api/v1/trials/questions/{qid}/answer", json={"answer": True}).status_code == 401
    listed = annotator.get(f"/api/v1/trials/questions?run={run.id}").json()  # anyone who reads sees them
    assert [(q["id"], q["kind"], q["answer"]) for q in listed] == [(qid, "place", None)]
    # only a reviewer or an admin answers: "the cell is clear" lets the arms move
    assert annotator.post(f"/api/v1/trials/questions/{qid}/answer", json={"answer": True}).status_code == 403
    bad = reviewer.post(f"/api/v1/trials/questions/{qid}/answer", json={"answer": "yes"})
    assert bad.status_code == 422 and "answer" in bad.text
    done = reviewer.post(f"/api/v1/trials/questions/{qid}/answer", json={"answer": False})
    assert done.status_code == 200 and done.json()["answer"] is False
    again = reviewer.post(f"/api/v1/trials/questions/{qid}/answer", json={"answer": True})
    assert again.status_code == 409 and "answered already (no)" in again.text
    assert reviewer.get("/api/v1/trials/questions").json() == []
    assert reviewer.post("/api/v1/trials/questions/999999/answer", json={"answer": True}).status_code == 404
