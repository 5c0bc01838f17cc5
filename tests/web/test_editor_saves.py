"""The editor's save path in a real Chromium: failed saves keep the edits, refusals name the label and are not
retried, merges keep both users' fields, leaving review never reloads over edits."""

from __future__ import annotations

import time

import pytest
from playwright.sync_api import Page, Route, expect

from tests.conftest import Api
from tests.web.conftest import Login, click_at, open_editor, wait_saved
from tests.web.test_editor import draw_triangle

pytestmark = pytest.mark.browser
LABELS = "**/api/v1/views/*/labels"


def _saves(page: Page) -> list[str]:
    """The label-set writes the page sends (method and URL), recorded as they go."""
    sent: list[str] = []
    page.on("request", lambda r: sent.append(r.method) if "/labels" in r.url and r.method in ("PATCH", "PUT") else None)
    return sent


def _leave_is_guarded(page: Page) -> bool:
    """Closing the page with unsaved edits raises the browser's beforeunload dialog."""
    dialogs: list[str] = []

    def on_dialog(dialog) -> None:  # type: ignore[no-untyped-def]
        dialogs.append(dialog.type)
        dialog.dismiss()  # stay on the page

    page.once("dialog", on_dialog)
    page.close(run_before_unload=True)
    deadline = time.monotonic() + 5
    while not dialogs and time.monotonic() < deadline:
        page.wait_for_timeout(50)
    return dialogs == ["beforeunload"]


def test_a_save_answered_500_keeps_the_edit_unsaved_retries_and_then_saves(
    login: Login, editor_view: dict[str, int], annotator: Api
) -> None:
    page = login("anna")
    open_editor(page, editor_view["view"])
    failing = {"on": True}

    def server_error(route: Route) -> None:
        if failing["on"] and route.request.method == "PATCH":
            route.fulfill(status=500, content_type="text/html", body="<html><body>Internal Server Error</body></html>")
        else:
            route.continue_()

    page.route(LABELS, server_error)
    sent = _saves(page)
    draw_triangle(page, [(400, 300), (520, 300), (460, 400)])
    expect(page.locator("#save-state")).to_have_text("not saved — retrying")
    expect(page.locator("#banner")).to_contain_text("Trying again in")
    assert page.evaluate("window.editor.store.dirty") is True
    assert annotator.get(f"/api/v1/views/{editor_view['view']}/labels").json()["count"] == 1  # nothing landed
    page.wait_for_timeout(1500)  # the first retry (after 1 s) fails too: backoff, not a busy loop
    assert 2 <= len(sent) <= 3
    failing["on"] = False
    wait_saved(page)  # the next retry gets through
    expect(page.locator("#banner")).to_be_hidden()  # cleared with its cause
    assert annotator.get(f"/api/v1/views/{editor_view['view']}/labels").json()["count"] == 2


def test_leaving_with_an_unsaved_edit_asks_first(login: Login, editor_view: dict[str, int]) -> None:
    page = login("anna")
    open_editor(page, editor_view["view"])
    page.route(
        LABELS,
        lambda route: route.fulfill(status=503, body="busy") if route.request.method == "PATCH" else route.continue_(),
    )
    draw_triangle(page, [(400, 300), (520, 300), (460, 400)])
    expect(page.locator("#save-state")).to_have_text("not saved — retrying")
    assert _leave_is_guarded(page)


def test_a_refused_save_names_the_label_and_field_and_is_not_retried(
    login: Login, editor_view: dict[str, int], annotator: Api
) -> None:
    page = login("anna")
    open_editor(page, editor_view["view"])
    sent = _saves(page)
    draw_triangle(page, [(400, 300), (520, 300), (460, 400)])
    wait_saved(page)
    page.fill("#instance", "99999999999999999999")
    page.locator("#instance").dispatch_event("change")
    expect(page.locator("#save-state")).to_have_text("not saved")
    banner = page.locator("#banner")
    expect(banner).to_contain_text("object · — · #100000000000000000000")  # the label as the list shows it
    expect(banner).to_contain_text("instance")
    expect(banner).not_to_contain_text("update[0]")
    count = len(sent)
    page.wait_for_timeout(3000)
    assert len(sent) == count  # a 422 is not retried
    assert page.evaluate("window.editor.store.dirty") is True
    page.fill("#instance", "7")
    page.locator("#instance").dispatch_event("change")
    wait_saved(page)
    expect(banner).to_be_hidden()
    labels = annotator.get(f"/api/v1/views/{editor_view['view']}/labels").json()["data"]
    assert sorted(lb["instance"] for lb in labels) == [1, 7]


def test_a_merge_keeps_both_users_changes_to_different_fields_and_asks_for_the_same_field(
    login: Login, editor_view: dict[str, int], annotator2: Api
) -> None:
    page = login("anna")
    open_editor(page, editor_view["view"])
    draft = f"/api/v1/labels/{editor_view['draft']}"
    # otto changes the draft's kind while anna edits its instance
    assert annotator2.patch(draft, json={"revision": 1, "kind": "barcode"}).status_code == 200
    click_at(page, 200, 160)
    page.fill("#instance", "5")
    page.locator("#instance").dispatch_event("change")
    expect(page.locator("#save-state")).to_have_text("conflict")
    page.click("#conflict-merge")
    wait_saved(page)
    merged = annotator2.get(draft).json()
    assert (merged["kind"], merged["instance"]) == ("barcode", 5)  # both fields kept
    # now both change the instance: the editor asks, and keeps the one chosen
    assert annotator2.patch(draft, json={"revision": merged["revision"], "instance": 8}).status_code == 200
    page.fill("#instance", "6")
    page.locator("#instance").dispatch_event("change")
    expect(page.locator("#save-state")).to_have_text("conflict")
    page.click("#conflict-merge")
    expect(page.locator("#banner")).to_contain_text("both changed these fields")
    expect(page.locator("#banner li")).to_contain_text("instance")
    page.check("#banner input[value=theirs]")
    page.click("#merge-done")
    wait_saved(page)
    assert annotator2.get(draft).json()["instance"] == 8
    assert page.locator("#instance").input_value() == "8"


def test_leaving_review_does_not_reload_over_conflicted_edits(
    login: Login, editor_view: dict[str, int], annotator2: Api
) -> None:
    page = login("rita")
    open_editor(page, editor_view["view"])
    annotator2.patch(f"/api/v1/labels/{editor_view['draft']}", json={"revision": 1, "instance": 3})
    draw_triangle(page, [(400, 300), (520, 300), (460, 400)])
    expect(page.locator("#save-state")).to_have_text("conflict")
    page.click("#review-accept")
    expect(page.locator("#banner")).to_contain_text("Save or resolve your edits before reviewing")
    assert page.locator("path.label").count() == 2  # the new triangle is still on screen
    assert page.evaluate("window.editor.store.conflict !== null")
    view = annotator2.get(f"/api/v1/views/{editor_view['view']}").json()
    assert view["review_status"] == "unreviewed"
