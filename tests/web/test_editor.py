"""The annotation editor in a real Chromium: drawing, editing, autosave, undo, drafts, conflicts, review."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

from tests.conftest import Api
from tests.web.conftest import Login, click_at, open_editor, to_screen, wait_saved

pytestmark = pytest.mark.browser


def draw_triangle(page: Page, points: Sequence[tuple[float, float]]) -> None:
    page.keyboard.press("p")
    for x, y in points:
        click_at(page, x, y)
    page.keyboard.press("Enter")


def test_draw_polygon_set_kind_and_product_autosave_and_reload(
    login: Login, editor_view: dict[str, int], annotator: Api
) -> None:
    page = login("anna")
    open_editor(page, editor_view["view"])
    draw_triangle(page, [(400, 300), (520, 300), (460, 400)])
    page.keyboard.press("2")  # brandname
    page.fill("#product", "aurora")
    page.locator("#product").dispatch_event("change")
    page.fill("#instance", "3")
    page.locator("#instance").dispatch_event("change")
    wait_saved(page)
    labels = annotator.get(f"/api/v1/views/{editor_view['view']}/labels").json()["data"]
    drawn = [label for label in labels if label["source"] == "manual"]
    assert len(drawn) == 1
    label = drawn[0]
    assert label["kind"] == "brandname" and label["instance"] == 3 and label["author"] == "anna"
    assert label["product_id"] == editor_view["product"] + 1
    xs = sorted(round(p[0]) for p in label["polygon"][0])
    assert xs == [400, 460, 520]
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    assert page.locator("path.label").count() == 2
    assert page.locator("#label-list li").filter(has_text="brandname · aurora · #3").count() == 1


def test_drag_vertex_then_undo_and_redo(login: Login, editor_view: dict[str, int], annotator: Api) -> None:
    page = login("anna")
    open_editor(page, editor_view["view"])
    click_at(page, 200, 160)  # select the draft
    expect(page.locator("circle.handle")).to_have_count(4)
    start = to_screen(page, 300, 100)
    end = to_screen(page, 340, 60)
    page.mouse.move(*start)
    page.mouse.down()
    page.mouse.move(*end, steps=8)
    page.mouse.up()
    wait_saved(page)
    moved = annotator.get(f"/api/v1/labels/{editor_view['draft']}").json()["polygon"][0]
    assert [round(v) for v in moved[1]] == [340, 60]
    page.keyboard.press("Control+z")
    wait_saved(page)
    assert [round(v) for v in annotator.get(f"/api/v1/labels/{editor_view['draft']}").json()["polygon"][0][1]] == [
        300,
        100,
    ]
    page.keyboard.press("Control+Shift+z")
    wait_saved(page)
    assert [round(v) for v in annotator.get(f"/api/v1/labels/{editor_view['draft']}").json()["polygon"][0][1]] == [
        340,
        60,
    ]


def test_rectangle_insert_and_delete_vertex_and_delete_label(
    login: Login, editor_view: dict[str, int], annotator: Api
) -> None:
    page = login("anna")
    open_editor(page, editor_view["view"])
    page.keyboard.press("r")
    page.mouse.move(*to_screen(page, 400, 260))
    page.mouse.down()
    page.mouse.move(*to_screen(page, 500, 340), steps=5)
    page.mouse.up()
    page.keyboard.press("v")
    expect(page.locator("circle.handle")).to_have_count(4)
    page.mouse.dblclick(*to_screen(page, 450, 260))  # on the top edge
    expect(page.locator("circle.handle")).to_have_count(5)
    page.keyboard.down("Alt")
    page.mouse.click(*to_screen(page, 500, 340))
    page.keyboard.up("Alt")
    expect(page.locator("circle.handle")).to_have_count(4)
    wait_saved(page)
    manual = [
        label
        for label in annotator.get(f"/api/v1/views/{editor_view['view']}/labels").json()["data"]
        if label["source"] == "manual"
    ]
    assert len(manual) == 1 and len(manual[0]["polygon"][0]) == 4
    page.keyboard.press("Delete")
    wait_saved(page)
    assert annotator.get(f"/api/v1/views/{editor_view['view']}/labels").json()["count"] == 1


def test_reviewer_accepts_a_draft(login: Login, editor_view: dict[str, int], reviewer: Api) -> None:
    page = login("rita")
    open_editor(page, editor_view["view"])
    expect(page.locator("path.draft")).to_have_count(1)
    click_at(page, 200, 160)
    page.keyboard.press("a")
    wait_saved(page)
    assert reviewer.get(f"/api/v1/labels/{editor_view['draft']}").json()["status"] == "accepted"
    expect(page.locator("path.draft")).to_have_count(0)


def test_conflict_between_two_editors_loses_nothing(login: Login, editor_view: dict[str, int], annotator: Api) -> None:
    first, second = login("anna"), login("otto")
    open_editor(first, editor_view["view"])
    open_editor(second, editor_view["view"])
    draw_triangle(first, [(400, 300), (520, 300), (460, 400)])
    wait_saved(first)
    draw_triangle(second, [(50, 300), (150, 300), (100, 400)])
    expect(second.locator("#save-state")).to_have_text("conflict")
    expect(second.locator("#banner")).to_contain_text("Someone else changed")
    # the second editor's edit is still on screen, the first one's is safe on the server
    assert second.locator("path.label").count() == 2
    assert annotator.get(f"/api/v1/views/{editor_view['view']}/labels").json()["count"] == 2
    second.click("#conflict-merge")
    wait_saved(second)
    expect(second.locator("path.label")).to_have_count(3)

    def manual_x() -> set[int]:
        labels = annotator.get(f"/api/v1/views/{editor_view['view']}/labels").json()["data"]
        return {round(lb["polygon"][0][0][0]) for lb in labels if lb["source"] == "manual"}

    assert manual_x() == {50, 400}
    # the first editor conflicts in turn on its next edit, and merges too: all three triangles survive
    first.keyboard.press("v")
    click_at(first, 200, 160)
    first.keyboard.press("3")  # change the draft's kind
    draw_triangle(first, [(200, 300), (300, 300), (250, 400)])
    expect(first.locator("#save-state")).to_have_text("conflict")
    first.click("#conflict-merge")
    wait_saved(first)
    assert manual_x() == {50, 200, 400}
    assert annotator.get(f"/api/v1/labels/{editor_view['draft']}").json()["kind"] == "barcode"
    expect(first.locator("path.label")).to_have_count(4)


def test_keyboard_shortcuts_help_and_navigation(login: Login, editor_view: dict[str, int]) -> None:
    page = login("anna")
    open_editor(page, editor_view["view"])
    page.keyboard.press("?")
    expect(page.locator("#help")).to_be_visible()
    page.keyboard.press("Escape")
    expect(page.locator("#help")).to_be_hidden()
    page.keyboard.press("3")
    expect(page.locator("#kind")).to_have_value("barcode")
    page.keyboard.press("r")
    expect(page.locator("button[data-tool=rect]")).to_have_class("active")
    page.keyboard.press("f")
    page.keyboard.press(".")
    page.wait_for_url(f"**/views/{editor_view['next']}/edit")
    page.wait_for_selector("body[data-ready='1']")
    page.keyboard.press(",")
    page.wait_for_url(f"**/views/{editor_view['view']}/edit")


def test_reviewer_rejects_and_annotator_sees_the_comment(login: Login, editor_view: dict[str, int]) -> None:
    reviewer = login("rita")
    open_editor(reviewer, editor_view["view"])
    reviewer.fill("#review-text", "brand name cut at the left edge")
    reviewer.click("#review-reject")
    expect(reviewer.locator("#review-status")).to_have_text("rejected")
    annotator = login("anna")
    annotator.goto(f"/datasets/{editor_view['dataset']}?state=rejected")
    expect(annotator.locator("[data-testid=view-count]")).to_have_text("1 view(s)")
    annotator.click("a.thumb.rejected")
    annotator.wait_for_selector("body[data-ready='1']")
    expect(annotator.locator("#banner")).to_contain_text("brand name cut at the left edge")
    expect(annotator.locator("#review-actions")).to_be_hidden()


def test_brandname_rotated_rectangle_marks_steep_angles_and_screenshot(
    login: Login, editor_view: dict[str, int], screenshots: Path
) -> None:
    page = login("anna")
    open_editor(page, editor_view["view"])
    page.keyboard.press("2")
    draw_triangle(page, [(400, 300), (560, 330), (550, 360), (395, 330)][:3])
    expect(page.locator("polygon.rrect.ok")).to_have_count(1)
    page.keyboard.press("2")
    page.keyboard.press("p")
    for x, y in [(560, 40), (590, 50), (540, 250), (510, 240)]:
        click_at(page, x, y)
    page.keyboard.press("Enter")
    expect(page.locator("polygon.rrect.bad")).to_have_count(1)
    expect(page.locator("#label-list")).to_contain_text("fails the rule")
    expect(page.locator("path.reading.guessed")).to_have_count(2)  # both read along their long side, guessed
    page.check("#depth-toggle")
    page.uncheck("#depth-toggle")
    wait_saved(page)
    page.screenshot(path=str(screenshots / "editor.png"))


def test_turning_a_brand_names_reading_direction_flips_the_rule(
    login: Login, editor_view: dict[str, int], annotator: Api
) -> None:
    """A level brand name passes while it reads left to right; turned upside down (Shift+T) it fails although its
    long side is still horizontal; T turns it by 90° counter-clockwise; the server stores each confirmed turn."""
    page = login("anna")
    open_editor(page, editor_view["view"])
    page.keyboard.press("2")
    page.keyboard.press("p")
    for x, y in [(300, 300), (460, 300), (460, 340), (300, 340)]:
        click_at(page, x, y)
    page.keyboard.press("Enter")
    wait_saved(page)
    arrow = page.locator("path.reading")
    expect(arrow).to_have_class("reading ok guessed")
    expect(page.locator("#label-list li.guessed")).to_have_count(1)

    def stored() -> dict[str, object]:
        labels = annotator.get(f"/api/v1/views/{editor_view['view']}/labels").json()["data"]
        manual: dict[str, object] = next(lb for lb in labels if lb["source"] == "manual")
        return manual

    assert stored()["reading_guessed"] is True and stored()["reading_deg"] == 0.0
    page.goto(f"/datasets/{editor_view['dataset']}?state=reading-guessed")  # the views with guesses to confirm
    expect(page.locator("[data-testid=view-count]")).to_have_text("1 view(s)")
    open_editor(page, editor_view["view"])
    click_at(page, 380, 320)  # select it again
    page.keyboard.press("Shift+T")
    expect(arrow).to_have_class("reading bad")
    expect(page.locator("polygon.rrect.bad")).to_have_count(1)
    wait_saved(page)
    label = stored()
    assert (label["reading_deg"], label["reading_guessed"], label["meets_criterion"]) == (180.0, False, False)
    assert label["angle_deg"] == 0.0  # the long side did not move
    page.keyboard.press("t")  # 180 + 90 = 270, i.e. -90: reading downwards
    wait_saved(page)
    assert stored()["reading_deg"] == -90.0
    page.keyboard.press("t")
    expect(arrow).to_have_class("reading ok")
    wait_saved(page)
    label = stored()
    assert (label["reading_deg"], label["meets_criterion"]) == (0.0, True)
    expect(page.locator("#label-list li.guessed")).to_have_count(0)
    page.goto(f"/datasets/{editor_view['dataset']}?state=reading-guessed")
    expect(page.locator("[data-testid=view-count]")).to_have_text("0 view(s)")
    open_editor(page, editor_view["view"])
    page.wait_for_selector("body[data-ready='1']")
    expect(page.locator("path.reading")).to_have_attribute("data-reading-deg", "0.0")
    expect(page.locator("path.reading")).to_have_class("reading ok")


def test_browse_grid_filters_and_keyboard(login: Login, editor_view: dict[str, int]) -> None:
    page = login("anna")
    page.click(f"a[href='/datasets/{editor_view['dataset']}']")
    expect(page.locator("[data-testid=view-count]")).to_have_text("2 view(s)")
    expect(page.locator("a.thumb.drafts")).to_have_count(1)
    expect(page.locator("a.thumb.unlabelled")).to_have_count(1)
    page.select_option("select[name=state]", "unlabelled")
    expect(page.locator("[data-testid=view-count]")).to_have_text("1 view(s)")
    page.select_option("select[name=state]", "")
    page.select_option("select[name=scene]", "s1")
    expect(page.locator("[data-testid=view-count]")).to_have_text("2 view(s)")
    page.keyboard.press("ArrowRight")
    page.keyboard.press("ArrowRight")
    page.keyboard.press("Enter")
    page.wait_for_url(f"**/views/{editor_view['next']}/edit")
