"""Brand names' reading direction: the directed ±45° rule, guesses from the long side, confirming and turning."""

from __future__ import annotations

from server.db import migrate
from tests.conftest import Api, Catalog
from tests.server.api.test_labels import make, tilted


def test_the_criterion_is_about_the_reading_direction_not_the_long_side(annotator: Api, catalog: Catalog) -> None:
    level = tilted(0)
    upright = make(annotator, catalog, polygon=level, reading_deg=0).json()
    upside_down = make(annotator, catalog, polygon=level, reading_deg=180).json()
    assert upright["meets_criterion"] is True and upside_down["meets_criterion"] is False
    assert upside_down["angle_deg"] == 0.0 and upside_down["reading_deg"] == 180.0
    assert upright["reading_guessed"] is False
    steep = make(annotator, catalog, polygon=tilted(40), reading_deg=-140).json()  # the 40° line, read downwards
    assert steep["meets_criterion"] is False
    minus = make(annotator, catalog, polygon=level, reading_deg=-180).json()
    assert minus["reading_deg"] == 180.0  # (-180, 180]


def test_a_reading_left_out_is_guessed_from_the_long_side_listed_and_confirmed(
    annotator: Api, catalog: Catalog
) -> None:
    guessed = make(annotator, catalog, polygon=tilted(30)).json()
    assert guessed["reading_guessed"] is True and abs(guessed["reading_deg"] - 30) < 1e-6
    assert guessed["meets_criterion"] is True
    listed = annotator.get("/api/v1/labels", params={"reading_guessed": "true"}).json()
    assert [lb["id"] for lb in listed["data"]] == [guessed["id"]]
    # the polygon turns: a guess follows the new long side
    moved = annotator.patch(f"/api/v1/labels/{guessed['id']}", json={"revision": 1, "polygon": tilted(20)}).json()
    assert moved["reading_guessed"] is True and abs(moved["reading_deg"] - 20) < 1e-6
    # someone turns it by 180°: confirmed, and now it fails the rule
    turned = annotator.patch(f"/api/v1/labels/{guessed['id']}", json={"revision": 2, "reading_deg": -160}).json()
    assert turned["reading_guessed"] is False and turned["reading_deg"] == -160 and turned["meets_criterion"] is False
    # a confirmed reading stays when the polygon is edited again
    again = annotator.patch(f"/api/v1/labels/{guessed['id']}", json={"revision": 3, "polygon": tilted(25)}).json()
    assert again["reading_deg"] == -160 and again["reading_guessed"] is False
    assert annotator.get("/api/v1/labels", params={"reading_guessed": "true"}).json()["count"] == 0
    history = annotator.get(f"/api/v1/labels/{guessed['id']}/history").json()
    assert "reading_deg" in history[2]["changed"] and history[2]["data"]["reading_deg"] == -160


def test_confirming_the_guessed_value_itself_clears_the_flag(annotator: Api, catalog: Catalog) -> None:
    guessed = make(annotator, catalog, polygon=tilted(10)).json()
    same = annotator.patch(
        f"/api/v1/labels/{guessed['id']}", json={"revision": 1, "reading_deg": guessed["reading_deg"]}
    ).json()
    assert same["reading_guessed"] is False and same["revision"] == 2


def test_only_brand_names_have_a_reading_and_it_is_an_angle(annotator: Api, catalog: Catalog) -> None:
    obj = make(annotator, catalog, kind="object", reading_deg=10)
    assert obj.status_code == 422 and "reading_deg" in obj.text and "only brand names" in obj.text
    for bad in (181, -181, "north"):
        answer = make(annotator, catalog, reading_deg=bad)
        assert answer.status_code == 422 and "reading_deg" in answer.text, (bad, answer.text)
    plain = make(annotator, catalog, kind="object").json()
    assert plain["reading_deg"] is None and plain["reading_guessed"] is False and plain["meets_criterion"] is True
    # an object turned into a brand name gets a guess; back to an object, it loses its reading
    brand = annotator.patch(f"/api/v1/labels/{plain['id']}", json={"revision": 1, "kind": "brandname"}).json()
    assert brand["reading_guessed"] is True and brand["reading_deg"] == 0.0
    back = annotator.patch(f"/api/v1/labels/{plain['id']}", json={"revision": 2, "kind": "object"}).json()
    assert back["reading_deg"] is None and back["reading_guessed"] is False


def test_the_migration_guesses_existing_brand_names_from_their_long_side(
    annotator: Api, catalog: Catalog, db_url: str
) -> None:
    brand = make(annotator, catalog, polygon=tilted(-30), reading_deg=150).json()
    obj = make(annotator, catalog, kind="object").json()
    migrate.downgrade(db_url, "0002")  # a catalog from before reading directions existed
    migrate.upgrade(db_url)
    after = annotator.get(f"/api/v1/labels/{brand['id']}").json()
    assert after["reading_guessed"] is True and abs(after["reading_deg"] - (-30)) < 1e-6
    assert after["meets_criterion"] is True
    plain = annotator.get(f"/api/v1/labels/{obj['id']}").json()
    assert plain["reading_deg"] is None and plain["reading_guessed"] is False
