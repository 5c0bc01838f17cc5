"""Browser fixtures: Debian's Chromium driven by Python Playwright against the app on a live uvicorn."""

from __future__ import annotations

import io
import shutil
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from PIL import Image, ImageDraw
from playwright.sync_api import Browser, Page, sync_playwright

from tests.conftest import Api, LiveServer

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


@pytest.fixture(scope="session")
def browser() -> Iterator[Browser]:
    if not shutil.which(CHROMIUM):
        pytest.fail(f"{CHROMIUM} is missing: `scripts/bootstrap --dev` installs Debian's chromium")
    with sync_playwright() as playwright:
        instance = playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        yield instance
        instance.close()


def scene_png(width: int = 640, height: int = 480) -> bytes:
    image = Image.new("RGB", (width, height), (150, 130, 105))
    draw = ImageDraw.Draw(image)
    draw.rectangle((100, 100, 300, 220), fill=(220, 70, 80))
    draw.rectangle((140, 140, 260, 180), fill=(240, 240, 240))
    out = io.BytesIO()
    image.save(out, format="PNG")
    return out.getvalue()


def depth_png(width: int = 640, height: int = 480) -> bytes:
    depth = np.full((height, width), 700, dtype=np.uint16)
    depth[100:220, 100:300] = 620
    out = io.BytesIO()
    Image.fromarray(depth).save(out, format="PNG")
    return out.getvalue()


@pytest.fixture
def editor_view(admin: Api) -> dict[str, int]:
    """A product, a dataset with two 640 × 480 views (the first with depth) and a synthetic draft label."""
    product = admin.post(
        "/api/v1/products",
        json={
            "slug": "cometa",
            "shape": "box",
            "brand_text": "COMETA",
            "size_mm": {"width": 140, "depth": 80, "height": 80},
        },
    ).json()
    admin.post(
        "/api/v1/products",
        json={
            "slug": "aurora",
            "shape": "box",
            "brand_text": "AURORA",
            "size_mm": {"width": 140, "depth": 80, "height": 80},
        },
    )
    dataset = admin.post("/api/v1/datasets", json={"name": "browser", "kind": "real_train"}).json()
    scene = admin.post("/api/v1/scenes", json={"dataset_id": dataset["id"], "name": "s1", "environment": "real"}).json()
    ids = []
    for index in range(2):
        files = {"colour": ("c.png", scene_png(), "image/png")}
        if index == 0:
            files["depth"] = ("d.png", depth_png(), "image/png")
        view = admin.post(
            "/api/v1/views",
            data={
                "scene_id": scene["id"],
                "index": index,
                "intrinsics": '{"fx": 615, "fy": 615, "cx": 320, "cy": 240}',
            },
            files=files,
        ).json()
        ids.append(view["id"])
    draft = admin.post(
        "/api/v1/labels",
        json={
            "view_id": ids[0],
            "kind": "object",
            "product_id": product["id"],
            "instance": 1,
            "source": "prelabel",
            "score": 0.9,
            "polygon": [[[100, 100], [300, 100], [300, 220], [100, 220]]],
        },
    ).json()
    return {"view": ids[0], "next": ids[1], "dataset": dataset["id"], "product": product["id"], "draft": draft["id"]}


Login = Callable[[str], Page]


@pytest.fixture
def login(browser: Browser, live_server: LiveServer) -> Iterator[Login]:
    """Open a fresh browser context and log in as one of the test users (password '<name>-password')."""
    contexts = []

    def open_as(name: str) -> Page:
        context = browser.new_context(viewport={"width": 1400, "height": 900}, base_url=live_server.url)
        contexts.append(context)
        page = context.new_page()
        page.goto("/login")
        page.fill("input[name=name]", name)
        page.fill("input[name=password]", f"{name}-password")
        page.click("button[type=submit]")
        page.wait_for_url(live_server.url + "/")
        return page

    yield open_as
    for context in contexts:
        context.close()


def open_editor(page: Page, view_id: int) -> None:
    page.goto(f"/views/{view_id}/edit")
    page.wait_for_selector("body[data-ready='1']")


def to_screen(page: Page, x: float, y: float) -> tuple[float, float]:
    """Image pixel → page coordinates, through the editor's current zoom and pan."""
    box = page.locator("#svg").bounding_box()
    assert box is not None
    ui = page.evaluate("({s: window.editor.ui.scale, tx: window.editor.ui.tx, ty: window.editor.ui.ty})")
    return box["x"] + ui["tx"] + x * ui["s"], box["y"] + ui["ty"] + y * ui["s"]


def click_at(page: Page, x: float, y: float) -> None:
    page.mouse.click(*to_screen(page, x, y))


def wait_saved(page: Page) -> None:
    page.wait_for_function(
        # a function, not an expression: Playwright evaluates expressions with eval, which the CSP forbids
        "() => document.getElementById('save-state').textContent === 'saved' && !window.editor.store.dirty"
    )
