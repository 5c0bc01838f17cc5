"""Labels: computed geometry, revisions and conflicts, bulk replace, history."""

from __future__ import annotations

import math

from tests.conftest import Api, Catalog, png_bytes

RECT = [[[10, 10], [50, 10], [50, 30], [10, 30]]]


def tilted(angle_deg: float, cx: float = 32, cy: float = 24, w: float = 40, h: float = 10) -> list[list[list[float]]]:
    t = math.radians(angle_deg)
    ux, uy, vx, vy = math.cos(t), -math.sin(t), math.sin(t), math.cos(t)
    return [
        [
            [cx + sx * w / 2 * ux + sy * h / 2 * vx, cy + sx * w / 2 * uy + sy * h / 2 * vy]
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]
    ]


def make(api: Api, catalog: Catalog, **fields: object):  # type: ignore[no-untyped-def]
    body = {"view_id": catalog.view_id, "kind": "brandname", "product_id": catalog.product_id, "polygon": RECT}
    return api.post("/api/v1/labels", json={**body, **fields})


def test_create_returns_computed_geometry(annotator: Api, catalog: Catalog) -> None:
    answer = make(annotator, catalog)
    assert answer.status_code == 201, answer.text
    label = answer.json()
    assert label["area"] == 800.0
    assert label["bbox"] == [10.0, 10.0, 40.0, 20.0]
    assert label["angle_deg"] == 0.0
    assert label["meets_criterion"] is True
    assert label["near_square"] is False
    assert label["author"] == "anna"
    assert (label["source"], label["status"], label["revision"]) == ("manual", "draft", 1)
    assert label["view_labels_revision"] == 2


def test_brandname_criterion_switches_at_45_degrees(annotator: Api, catalog: Catalog) -> None:
    inside = make(annotator, catalog, polygon=tilted(40)).json()
    outside = make(annotator, catalog, polygon=tilted(50)).json()
    assert abs(inside["angle_deg"] - 40) < 1e-6 and inside["meets_criterion"] is True
    assert abs(outside["angle_deg"] - 50) < 1e-6 and outside["meets_criterion"] is False
    hidden = make(annotator, catalog, polygon=tilted(10), visible_fraction=0.3).json()
    assert hidden["meets_criterion"] is False


def test_update_with_current_revision_then_stale_revision_conflicts(
    annotator: Api, annotator2: Api, catalog: Catalog
) -> None:
    label = make(annotator, catalog).json()
    first = annotator.patch(f"/api/v1/labels/{label['id']}", json={"revision": 1, "polygon": tilted(30)})
    assert first.status_code == 200, first.text
    assert first.json()["revision"] == 2
    assert abs(first.json()["angle_deg"] - 30) < 1e-6
    # a second editor who also saw revision 1 loses, and is shown the winner's state
    second = annotator2.patch(f"/api/v1/labels/{label['id']}", json={"revision": 1, "instance": 4})
    assert second.status_code == 409
    current = second.json()["current"]
    assert current["revision"] == 2
    assert abs(current["angle_deg"] - 30) < 1e-6
    assert current["instance"] == 0
    # the loser retries on the current revision and both edits are there
    retry = annotator2.patch(f"/api/v1/labels/{label['id']}", json={"revision": 2, "instance": 4})
    assert retry.status_code == 200
    final = annotator.get(f"/api/v1/labels/{label['id']}").json()
    assert final["instance"] == 4 and abs(final["angle_deg"] - 30) < 1e-6 and final["revision"] == 3


def test_annotator_cannot_accept_but_reviewer_can(annotator: Api, reviewer: Api, catalog: Catalog) -> None:
    label = make(annotator, catalog).json()
    denied = annotator.patch(f"/api/v1/labels/{label['id']}", json={"revision": 1, "status": "accepted"})
    assert denied.status_code == 403
    assert "status" in denied.json()["detail"]
    assert annotator.get(f"/api/v1/labels/{label['id']}").json()["status"] == "draft"
    accepted = reviewer.patch(f"/api/v1/labels/{label['id']}", json={"revision": 1, "status": "accepted"})
    assert accepted.status_code == 200
    assert accepted.json()["status"] == "accepted"
    assert make(annotator, catalog, status="rejected").status_code == 403


def test_delete_with_stale_revision_conflicts(annotator: Api, annotator2: Api, catalog: Catalog) -> None:
    label = make(annotator, catalog).json()
    annotator.patch(f"/api/v1/labels/{label['id']}", json={"revision": 1, "instance": 2})
    stale = annotator2.delete(f"/api/v1/labels/{label['id']}", params={"revision": 1})
    assert stale.status_code == 409
    assert annotator.get(f"/api/v1/labels/{label['id']}").status_code == 200
    gone = annotator2.delete(f"/api/v1/labels/{label['id']}", params={"revision": 2})
    assert gone.status_code == 200
    assert annotator.get(f"/api/v1/labels/{label['id']}").status_code == 404


def test_history_records_who_changed_what(annotator: Api, reviewer: Api, catalog: Catalog) -> None:
    label = make(annotator, catalog).json()
    reviewer.patch(f"/api/v1/labels/{label['id']}", json={"revision": 1, "status": "rejected"})
    annotator.delete(f"/api/v1/labels/{label['id']}")
    history = annotator.get(f"/api/v1/labels/{label['id']}/history").json()
    assert [(h["action"], h["author"], h["revision"]) for h in history] == [
        ("create", "anna", 1),
        ("update", "rita", 2),
        ("delete", "anna", 3),
    ]
    assert history[1]["changed"] == ["status"]
    assert history[1]["data"]["status"] == "rejected"
    assert annotator.get("/api/v1/labels/999999/history").status_code == 404


def test_bulk_replace_creates_updates_and_deletes(annotator: Api, catalog: Catalog) -> None:
    keep = make(annotator, catalog).json()
    drop = make(annotator, catalog, kind="barcode").json()
    current = annotator.get(f"/api/v1/views/{catalog.view_id}/labels").json()
    assert current["count"] == 2
    body = {
        "labels_revision": current["labels_revision"],
        "labels": [
            {**{k: keep[k] for k in ("id", "kind", "product_id", "polygon")}, "instance": 3},
            {"kind": "object", "polygon": [[[0, 0], [64, 0], [64, 48], [0, 48]]]},
        ],
    }
    answer = annotator.put(f"/api/v1/views/{catalog.view_id}/labels", json=body)
    assert answer.status_code == 200, answer.text
    result = answer.json()
    assert result["labels_revision"] == current["labels_revision"] + 1
    by_kind = {label["kind"]: label for label in result["data"]}
    assert set(by_kind) == {"brandname", "object"}
    assert by_kind["brandname"]["id"] == keep["id"] and by_kind["brandname"]["instance"] == 3
    assert by_kind["brandname"]["revision"] == 2
    assert by_kind["object"]["area"] == 64 * 48
    assert annotator.get(f"/api/v1/labels/{drop['id']}").status_code == 404
    assert annotator.get(f"/api/v1/labels/{drop['id']}/history").json()[-1]["action"] == "delete"


def test_bulk_replace_with_stale_revision_keeps_both_writers_data(
    annotator: Api, annotator2: Api, catalog: Catalog
) -> None:
    seen = annotator.get(f"/api/v1/views/{catalog.view_id}/labels").json()["labels_revision"]
    # writer 2 adds a label in the meantime
    theirs = make(annotator2, catalog, kind="object").json()
    mine = {"labels_revision": seen, "labels": [{"kind": "barcode", "polygon": RECT}]}
    answer = annotator.put(f"/api/v1/views/{catalog.view_id}/labels", json=mine)
    assert answer.status_code == 409
    current = answer.json()["current"]
    assert [label["id"] for label in current["data"]] == [theirs["id"]]
    # nothing of the stale write landed, writer 2's label is intact
    stored = annotator.get(f"/api/v1/views/{catalog.view_id}/labels").json()
    assert [label["kind"] for label in stored["data"]] == ["object"]
    # merging on the current revision keeps both
    merged = {
        "labels_revision": current["labels_revision"],
        "labels": [
            {"id": theirs["id"], "kind": "object", "polygon": theirs["polygon"]},
            {"kind": "barcode", "polygon": RECT},
        ],
    }
    assert annotator.put(f"/api/v1/views/{catalog.view_id}/labels", json=merged).status_code == 200
    assert sorted(x["kind"] for x in annotator.get(f"/api/v1/views/{catalog.view_id}/labels").json()["data"]) == [
        "barcode",
        "object",
    ]


def test_bulk_replace_failure_stores_nothing(annotator: Api, catalog: Catalog) -> None:
    before = annotator.get(f"/api/v1/views/{catalog.view_id}/labels").json()
    body = {
        "labels_revision": before["labels_revision"],
        "labels": [{"kind": "object", "polygon": RECT}, {"kind": "object", "polygon": [[[0, 0], [1, 1]]]}],
    }
    answer = annotator.put(f"/api/v1/views/{catalog.view_id}/labels", json=body)
    assert answer.status_code == 422
    assert answer.json()["errors"][0]["field"] == "labels[1].polygon[0]"
    after = annotator.get(f"/api/v1/views/{catalog.view_id}/labels").json()
    assert after == before


def test_bulk_replace_rejects_foreign_label_ids(annotator: Api, admin: Api, catalog: Catalog) -> None:
    other_view = admin.post(
        "/api/v1/views",
        data={"scene_id": catalog.scene_id, "index": 1, "intrinsics": '{"fx": 60, "fy": 60, "cx": 32, "cy": 24}'},
        files={"colour": ("c.png", png_bytes(seed=3), "image/png")},
    ).json()
    foreign = annotator.post(
        "/api/v1/labels", json={"view_id": other_view["id"], "kind": "object", "polygon": RECT}
    ).json()
    rev = annotator.get(f"/api/v1/views/{catalog.view_id}/labels").json()["labels_revision"]
    body = {"labels_revision": rev, "labels": [{"id": foreign["id"], "kind": "object", "polygon": RECT}]}
    answer = annotator.put(f"/api/v1/views/{catalog.view_id}/labels", json=body)
    assert answer.status_code == 422
    assert answer.json()["errors"][0]["field"] == "labels[0].id"


def test_review_accepts_drafts_and_keeps_comment(annotator: Api, reviewer: Api, catalog: Catalog) -> None:
    rev = make(annotator, catalog).json()["view_labels_revision"]
    review = f"/api/v1/views/{catalog.view_id}/review"
    denied = annotator.post(review, json={"status": "accepted", "labels_revision": rev})
    assert denied.status_code == 403
    rejected = reviewer.post(review, json={"status": "rejected", "comment": "brand cut", "labels_revision": rev})
    assert rejected.status_code == 200
    seen = annotator.get(f"/api/v1/views/{catalog.view_id}").json()
    assert (seen["review_status"], seen["review_comment"], seen["reviewed_by"]) == ("rejected", "brand cut", "rita")
    assert reviewer.post(review, json={"status": "accepted", "labels_revision": rev}).status_code == 200
    labels = annotator.get(f"/api/v1/views/{catalog.view_id}/labels").json()["data"]
    assert [label["status"] for label in labels] == ["accepted"]
    stats = annotator.get(f"/api/v1/datasets/{catalog.dataset_id}/stats").json()
    assert stats["reviewed_fraction"] == 1.0 and stats["labels"] == {"brandname": 1}


def test_label_listing_filters(annotator: Api, reviewer: Api, catalog: Catalog) -> None:
    make(annotator, catalog)
    make(annotator, catalog, kind="object")
    make(reviewer, catalog, kind="object", status="accepted", source="prelabel", score=0.9)
    assert annotator.get("/api/v1/labels", params={"kind": "object"}).json()["count"] == 2
    accepted = annotator.get("/api/v1/labels", params={"status": "accepted", "source": "prelabel"}).json()
    assert accepted["count"] == 1 and accepted["data"][0]["score"] == 0.9
    assert annotator.get("/api/v1/labels", params={"view_id": catalog.view_id, "limit": 2}).json()["count"] == 3
