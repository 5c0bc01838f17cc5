"""No script from data: names and comments made of markup stay text in every page (real Chromium), the pages
send a Content-Security-Policy, and the API reference works from local files."""

from __future__ import annotations

from pathlib import Path

import pytest
from playwright.sync_api import Dialog, expect

from tests.conftest import Api
from tests.web.conftest import Login, open_editor

pytestmark = pytest.mark.browser
WEB = Path(__file__).resolve().parents[2] / "web"
PAYLOAD = "<img src=x onerror=alert(1)>"
COMMENT = "<!--<script>alert(3)</script>"


def test_no_static_code_builds_html_from_strings() -> None:
    offenders = [
        f"{path.relative_to(WEB)}:{n}"
        for path in WEB.rglob("*.js")
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if "innerHTML" in line or "outerHTML" in line or "insertAdjacentHTML" in line or "document.write" in line
    ]
    assert offenders == []


def test_templates_hold_no_inline_script_or_handlers() -> None:
    """The CSP forbids inline script: every <script> names a file or holds JSON data, no on…= handlers."""
    import re

    found = []
    for path in (WEB / "templates").glob("*.html"):
        text = path.read_text()
        found += [f"{path.name}: {m}" for m in re.findall(r"\son[a-z]+\s*=", text)]
        for tag in re.findall(r"<script\b[^>]*>", text):
            if "src=" not in tag and 'type="application/json"' not in tag:
                found.append(f"{path.name}: {tag}")
    assert found == []


def test_markup_in_names_and_comments_stays_text(
    login: Login, editor_view: dict[str, int], admin: Api, reviewer: Api
) -> None:
    product = admin.post(
        "/api/v1/products",
        json={
            "slug": "hostile",
            "shape": "box",
            "brand_text": PAYLOAD,
            "size_mm": {"width": 10, "depth": 10, "height": 10},
        },
    )
    assert product.status_code == 201, product.text
    revision = reviewer.get(f"/api/v1/views/{editor_view['view']}/labels").json()["labels_revision"]
    review = reviewer.post(
        f"/api/v1/views/{editor_view['view']}/review",
        json={"status": "rejected", "comment": COMMENT, "labels_revision": revision},
    )
    assert review.status_code == 200, review.text
    page = login("anna")
    dialogs: list[str] = []

    def on_dialog(dialog: Dialog) -> None:
        dialogs.append(dialog.message)
        dialog.dismiss()

    page.on("dialog", on_dialog)
    page.goto(f"/datasets/{editor_view['dataset']}")
    open_editor(page, editor_view["view"])  # the editor starts although its page data holds the comment
    expect(page.locator("#review-comment")).to_contain_text(COMMENT)
    options = page.locator("#product-list option")
    assert PAYLOAD in [options.nth(i).text_content() for i in range(options.count())]
    assert page.locator("img[src=x]").count() == 0
    assert dialogs == []


def test_pages_and_the_api_send_security_headers(anonymous: Api, admin: Api) -> None:
    for url, who in (("/login", anonymous), ("/api/v1/products", admin), ("/static/style.css", anonymous)):
        answer = who.get(url)
        headers = answer.headers
        csp = headers["content-security-policy"]
        assert "script-src 'self'" in csp and "unsafe-inline" not in csp and "frame-ancestors 'none'" in csp, url
        assert headers["x-content-type-options"] == "nosniff" and headers["x-frame-options"] == "DENY", url
        assert headers["referrer-policy"] == "same-origin", url


def test_the_api_reference_works_from_local_files(login: Login) -> None:
    page = login("anna")
    outside: list[str] = []
    page.on(
        "request", lambda r: outside.append(r.url) if not r.url.startswith(page.url.split("/login")[0][:22]) else None
    )
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.goto("/docs")
    expect(page.locator(".opblock").first).to_be_visible(timeout=20_000)
    assert page.locator(".opblock").count() > 20
    assert not [u for u in outside if not u.startswith(("http://127.0.0.1", "data:"))]
    assert not [e for e in errors if "Content Security Policy" in e]
