"""The benchmark page shows each subset's counts beside the paper's and a sample view that loads."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import select

from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import User
from server.services.benchmark import build_benchmark
from server.services.product_assets import install_demo_catalog
from tests.web.conftest import Login

pytestmark = [pytest.mark.browser, pytest.mark.sqlite_only]


def test_the_benchmark_page_shows_every_subset_with_a_sample(
    login: Login, database: Database, blobs: BlobStore, screenshots: Path
) -> None:
    with database.write_session() as session:
        install_demo_catalog(session, blobs)
        session.commit()
        admin = session.scalar(select(User).where(User.name == "admin"))
        assert admin is not None
        report = build_benchmark(session, blobs, "bench", admin, seed=3, scale=0.04)
    page = login("anna")

    page.goto(f"/datasets/{report.dataset_id}")
    page.click("a.benchmark-link")
    page.wait_for_url(f"**/datasets/{report.dataset_id}/benchmark")
    rows = page.locator("tr[data-subset]")
    assert rows.count() == 6
    subsets = [rows.nth(i).get_attribute("data-subset") for i in range(6)]
    assert subsets == ["single-1", "duplicated-2", "multiple-2", "clutter-3", "clutter-5", "clutter-7"]
    page.wait_for_function("() => [...document.querySelectorAll('img.sample')].every(i => i.complete)")
    widths = page.eval_on_selector_all("img.sample", "imgs => imgs.map(i => i.naturalWidth)")
    assert len(widths) == 6 and all(w > 0 for w in widths)
    single = [c.strip() for c in rows.nth(0).locator("td").all_inner_texts()]
    counts = {r.subset.value: r for r in report.subsets}
    assert single[1:7] == [str(x) for x in (2, 50, 2, 50, counts["single-1"].visible_brandnames, 50)]
    page.screenshot(path=str(screenshots / "benchmark.png"), full_page=True)
    page.locator("tr[data-subset='clutter-7'] a").first.click()
    page.wait_for_url("**subset=clutter-7")
    assert page.locator(".thumb").count() == 1
