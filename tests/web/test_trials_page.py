"""The trials page: Table III with its intervals, the plot of baseline against active place success (one bar per
rate that exists), the list of trials, and a clicked trial's state timeline and key frames."""

from __future__ import annotations

from pathlib import Path

import pytest
from playwright.sync_api import Browser, expect

from server.blobs import BlobStore
from server.db.engine import Database
from tests.conftest import LiveServer
from tests.server.services.test_trials_report import fill
from tests.server.services.test_trials_store import build_bench
from tests.web.conftest import Login

pytestmark = [pytest.mark.browser, pytest.mark.sqlite_only]


def test_the_trials_page_shows_table_iii_the_plot_and_a_trials_timeline(
    login: Login, database: Database, blobs: BlobStore, screenshots: Path
) -> None:
    with database.write_session() as session:
        fill(session, blobs, build_bench(session), keyframes=True)
    page = login("anna")
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.click("[data-testid=nav-trials]")
    page.wait_for_url("**/trials")
    page.wait_for_selector("body[data-ready='1']")

    def cell(row: str, column: str) -> str:
        return " ".join(page.locator(f"tr[data-row='{row}'] td[data-cell='{column}']").inner_text().split())

    assert page.locator("#table3 tbody tr").count() == 12
    assert cell("single-1", "trials") == "2"
    assert cell("single-1", "baseline.pick") == "1.00 [0.34, 1.00]"
    assert cell("single-1", "baseline.place") == "0.50 [0.09, 0.91]"
    assert cell("single-1", "active.place") == "-"
    assert cell("clutter-3/down", "baseline.pick") == "-"  # the baseline cannot try brand-down objects
    assert cell("clutter-3/down", "active.second_pick") == "0.50 [0.09, 0.91]"
    assert cell("clutter-3/up", "active.first_pick") == "1.00 [0.21, 1.00]"
    assert cell("clutter-7/up", "baseline.place") == "-"
    assert page.locator("#retries tbody tr").count() == 4

    # place success: baseline on Single-1, Duplicated-2, Clutter-3 BN-UP; active on both Clutter-3 rows
    bars = page.locator("#plot rect.bar")
    assert bars.count() == 5
    assert page.locator("#plot rect.bar[data-method='active']").count() == 2
    assert page.locator("#plot line.whisker").count() == 5 * 3
    assert page.locator("#plot .legend text").count() >= 2
    heights = page.eval_on_selector_all("#plot rect.bar", "bars => bars.map(b => +b.getAttribute('height'))")
    assert max(heights) > 2 * min(heights)  # 1.00 beside 0.00 / 0.50: heights follow the rates

    rows = page.locator("#trial-list tbody tr")
    assert rows.count() == 12  # the newest baseline run's 9 (2 retries) and the active run's 3
    assert page.locator("[data-testid=trial-count]").inner_text() == "12 of 12 trial(s)"
    page.select_option("#trial-filters select[name=outcome]", "skipped")
    assert rows.count() == 2
    page.select_option("#trial-filters select[name=outcome]", "")
    page.select_option("#trial-filters select[name=method]", "active")
    assert rows.count() == 3

    assert page.locator("#trial-detail").is_hidden()
    rows.last.click()
    page.wait_for_selector("#trial-detail:not([hidden]) #timeline rect.segment")
    states = page.eval_on_selector_all("#timeline rect.segment", "rects => rects.map(r => r.dataset.state)")
    assert states == ["perceive", "plan", "pick", "place"]
    assert page.locator("#timeline line.transition").count() == 3
    assert "pick → place: held" in page.locator("#transitions").inner_text()
    assert (
        "Trial" in page.locator("#trial-title").inner_text()
        and "clutter-3-000" in page.locator("#trial-title").inner_text()
    )
    page.wait_for_function("() => [...document.querySelectorAll('#keyframes img')].every(i => i.complete)")
    widths = page.eval_on_selector_all("#keyframes img", "imgs => imgs.map(i => i.naturalWidth)")
    assert widths == [32, 32, 32]
    moments = page.locator("#keyframes .tag").all_inner_texts()
    assert moments == ["perceive", "lift", "place"]
    assert page.locator("#traces polyline.trace").count() == 1
    assert errors == []
    page.screenshot(path=str(screenshots / "trials.png"), full_page=True)


def test_the_trials_page_without_trials_and_with_a_wrong_benchmark(
    login: Login, database: Database, blobs: BlobStore, browser: Browser, live_server: LiveServer
) -> None:
    page = login("anna")
    page.goto("/trials")
    assert "No benchmark yet" in page.locator("main").inner_text()
    with database.write_session() as session:
        build_bench(session)
    answer = page.goto("/trials?benchmark=nope")
    assert answer is not None and answer.status == 400
    assert "benchmark: no dataset named 'nope'" in page.locator("[role=alert]").inner_text()
    empty = page.goto("/trials?benchmark=bench")
    assert empty is not None and empty.status == 200
    page.wait_for_selector("body[data-ready='1']")
    assert page.locator("#plot rect.bar").count() == 0 and "no trials yet" in (
        page.locator("#plot").text_content() or ""
    )
    assert page.locator("[data-testid=trial-count]").inner_text() == "0 of 0 trial(s)"
    context = browser.new_context(base_url=live_server.url)
    anonymous = context.new_page()
    anonymous.goto("/trials")
    assert "/login?next=/trials" in anonymous.url
    context.close()


def test_the_cells_questions_are_answered_on_the_trials_page(
    login: Login, database: Database, blobs: BlobStore, screenshots: Path
) -> None:
    from sqlalchemy import select

    from server.db.models import OperatorQuestion
    from server.services.operator_questions import answer, ask
    from server.services.trials_store import open_run

    with database.write_session() as session:
        fill(session, blobs, build_bench(session))
        run = open_run(session, "bench", "baseline", "fcn", None, 100, {"name": "cell", "real": True}, None)
        place = ask(session, run.id, "place", "single-1-000", 1, "Is demo-iris (object 1) in bin A1, brand out?").id
        taken = ask(session, run.id, "in_tote", "single-1-000", 2, "Does demo-juno still lie in the tote?").id
        session.commit()
    page = login("rita")  # a reviewer: answering lets the arms move
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(page.url.rsplit("/", 1)[0] + "/trials?benchmark=bench")
    questions = page.locator("[data-testid=question]")
    questions.first.wait_for()
    assert questions.count() == 2
    assert "in bin A1, brand out?" in questions.nth(0).inner_text()
    page.screenshot(path=str(screenshots / "trials-questions.png"))
    page.click(f"button[data-question='{place}'][data-testid=answer-yes]")
    expect(questions).to_have_count(1)
    # someone at another screen answers the other one, while this page still shows it (its list held back)
    stale = page.evaluate("fetch('/api/v1/trials/questions').then(r => r.text())")
    page.route("**/api/v1/trials/questions", lambda route: route.fulfill(body=stale, content_type="application/json"))
    with database.write_session() as session:
        answer(session, taken, True, None)
    page.click(f"button[data-question='{taken}'][data-testid=answer-no]")
    error = page.locator("#question-error")
    error.wait_for()
    assert "answered already (yes)" in error.inner_text()
    with database.read_session() as session:
        rows = {q.id: q for q in session.scalars(select(OperatorQuestion))}
    assert rows[place].answer is True and rows[place].answered_by_id is not None
    assert rows[taken].answer is True and rows[taken].answered_by_id is None  # not overwritten by the late "no"
    # the real cell's runs have a table of their own: the simulated one is the default
    assert page.locator("[data-testid=cell-choice]").input_value() == "sim"
    assert "seed 100" not in page.locator("[data-testid=runs]").inner_text()
    page.unroute("**/api/v1/trials/questions")
    page.select_option("[data-testid=cell-choice]", "real")
    page.wait_for_url("**cell=real**")
    assert "baseline: run" in page.locator("[data-testid=runs]").inner_text()
    assert "seed 100" in page.locator("[data-testid=runs]").inner_text()
    assert errors == []
