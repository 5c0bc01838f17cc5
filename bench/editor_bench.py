"""The editor at scale in headless Chromium (Playwright): a view with 3,000 polygons (60,000 vertices).

Prints the time from navigation to the editor being ready with every polygon drawn; the editor's real autosave of
a vertex edit (drag a vertex, let go, the PATCH of the changes it sends), as server time (request sent to first
byte of the answer) p50 / p95 over 20 edits and the reply's size, beside the simplest baseline, the whole-set PUT
the editor used to send; and, over a 2-second vertex drag, the p95 interval between animation frames recorded
*while* the pointer moves, the pointer moves the page handled, and the long tasks (> 50 ms). Targets: open < 1 s,
autosave p95 ≤ 50 ms and reply ≤ 10 kB, frame p95 ≤ 20 ms, no long task.

    python bench/editor_bench.py [--polygons 3000] [--vertices 20] [--edits 20]
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
from catalog_seed import colour_png
from playwright.sync_api import Page, sync_playwright

from labeling.vocabulary import Environment, LabelKind
from server.blobs import BlobStore
from server.db import migrate
from server.db.engine import Database
from server.db.enums import DatasetKind, Role
from server.schemas.datasets import DatasetCreate
from server.schemas.labels import LabelFields
from server.schemas.scenes import SceneCreate
from server.schemas.users import UserCreate
from server.schemas.views import Intrinsics, ViewMeta
from server.services.datasets import create_dataset
from server.services.labels import add_label
from server.services.scenes import create_scene
from server.services.users import create_user
from server.services.views import create_view

ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
# Started, not awaited: the probe runs in the page while the bench moves the pointer, and is collected after.
FRAME_PROBE = """() => { window.__probe = new Promise((resolve) => {
  const frames = []; const long = []; const moves = [];
  const observer = new PerformanceObserver((list) => long.push(...list.getEntries().map((e) => e.duration)));
  observer.observe({ entryTypes: ["longtask"] });
  const onMove = (e) => moves.push(e.timeStamp);
  window.addEventListener("pointermove", onMove, true);
  const start = performance.now();
  function tick(t) {
    frames.push(t);
    if (t - start < 2200) requestAnimationFrame(tick);
    else {
      observer.disconnect(); window.removeEventListener("pointermove", onMove, true);
      resolve({ frames, long, moves });
    }
  }
  requestAnimationFrame(tick);
}); }"""


def seed(tmp: Path, polygons: int, vertices: int) -> tuple[int, str]:
    url = f"sqlite:///{tmp}/editor.db"
    migrate.upgrade(url)
    db = Database(url)
    with db.write_session() as session:
        created = create_user(session, UserCreate(name="bench", role=Role.admin, password="bench-password"))
        user = created.user
        dataset = create_dataset(session, DatasetCreate(name="editor", kind=DatasetKind.other))
        scene = create_scene(
            session, SceneCreate(dataset_id=dataset.id, name="dense", environment=Environment.real), commit=False
        )
        meta = ViewMeta(scene_id=scene.id, index=0, intrinsics=Intrinsics(fx=615, fy=615, cx=320, cy=240))
        view = create_view(session, BlobStore(tmp / "blobs"), meta, colour_png(), commit=False)
        columns = math.ceil(math.sqrt(polygons * 640 / 480))
        step = 640 / columns
        for i in range(polygons):
            cx, cy = step * (i % columns + 0.5), step * (i // columns + 0.5)
            r = step * 0.4
            ring = [
                [cx + r * math.cos(2 * math.pi * k / vertices), cy + r * math.sin(2 * math.pi * k / vertices)]
                for k in range(vertices)
            ]
            add_label(session, view, LabelFields(kind=LabelKind.object, polygon=[ring]), user)
        session.commit()
        view_id = view.id
    db.dispose()
    return view_id, created.token


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[int(q * (len(ordered) - 1))]


def autosaves(page: Page, edits: int) -> tuple[list[float], list[int]]:
    """Drag a vertex of the selected label by a pixel, let go, and time the PATCH the autosave sends."""
    times: list[float] = []
    sizes: list[int] = []
    for i in range(edits):
        handle = page.locator("circle.handle").first.bounding_box()
        assert handle is not None
        x, y = handle["x"] + handle["width"] / 2, handle["y"] + handle["height"] / 2
        with page.expect_response(lambda r: r.request.method == "PATCH" and "/labels" in r.url) as answer:
            page.mouse.move(x, y)
            page.mouse.down()
            sign = 1 if i % 2 == 0 else -1  # out and back: the ring stays a simple polygon
            page.mouse.move(x + sign, y, steps=3)
            page.mouse.up()
        response = answer.value
        assert response.ok, response.text()
        timing = response.request.timing
        times.append(timing["responseStart"] - timing["requestStart"])
        sizes.append(len(response.body()))
        page.wait_for_function("() => document.getElementById('save-state').textContent === 'saved'")
    return times, sizes


def full_set_puts(base: str, token: str, view_id: int, rounds: int = 5) -> tuple[list[float], int]:
    """The baseline: the whole label set PUT back (one vertex moved), as the editor saved before."""
    headers = {"Authorization": f"Bearer {token}"}
    times = []
    size = 0
    with httpx.Client(base_url=base, headers=headers, timeout=60) as client:
        for i in range(rounds):
            current = client.get(f"/api/v1/views/{view_id}/labels").json()
            items = [{k: lb[k] for k in ("id", "kind", "product_id", "instance", "polygon")} for lb in current["data"]]
            items[0]["polygon"][0][0][0] += 0.5 if i % 2 else -0.5
            body = {"labels_revision": current["labels_revision"], "labels": items}
            start = time.perf_counter()
            answer = client.put(f"/api/v1/views/{view_id}/labels", json=body)
            times.append((time.perf_counter() - start) * 1000)
            assert answer.status_code == 200, answer.text[:300]
            size = len(answer.content)
    return times, size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--polygons", type=int, default=3000)
    parser.add_argument("--vertices", type=int, default=20)
    parser.add_argument("--edits", type=int, default=20, help="vertex edits whose autosave is timed")
    args = parser.parse_args()
    print(f"cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        view_id, token = seed(tmp, args.polygons, args.vertices)
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp), "TEXTPNP_DATABASE_URL": f"sqlite:///{tmp}/editor.db"}
        server = subprocess.Popen(
            [str(Path(sys.executable).with_name("textpnp")), "serve", "--port", str(port)],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        base = f"http://127.0.0.1:{port}"
        try:
            for _ in range(100):
                try:
                    httpx.get(f"{base}/login", timeout=1)
                    break
                except httpx.HTTPError:
                    time.sleep(0.2)
            with sync_playwright() as playwright:
                browser = playwright.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
                page = browser.new_page(viewport={"width": 1400, "height": 900})
                page.goto(f"{base}/login")
                page.fill("input[name=name]", "bench")
                page.fill("input[name=password]", "bench-password")
                page.click("button[type=submit]")
                page.wait_for_url(f"{base}/")
                opens = []
                for _ in range(3):
                    page.goto(f"{base}/views/{view_id}/edit")
                    page.wait_for_selector("body[data-ready='1']")
                    page.wait_for_function(f"() => document.querySelectorAll('path.label').length === {args.polygons}")
                    opens.append(page.evaluate("performance.now()"))
                print(f"open {args.polygons} polygons: {min(opens):.0f} ms")
                key = page.evaluate(
                    "[...window.editor.store.labels.keys()][Math.floor(window.editor.store.labels.size / 2)]"
                )
                page.click(f"path[data-key='{key}']", force=True)
                page.wait_for_selector("circle.handle")
                handle = page.locator("circle.handle").first.bounding_box()
                assert handle is not None
                x, y = handle["x"] + handle["width"] / 2, handle["y"] + handle["height"] / 2
                times, sizes = autosaves(page, args.edits)
                print(f"autosave p50 (vertex edit, PATCH of the changes, server time): {percentile(times, 0.5):.1f} ms")
                print(
                    f"autosave p95 (vertex edit, PATCH of the changes, server time): {percentile(times, 0.95):.1f} ms"
                )
                print(f"autosave reply size: {max(sizes)} bytes")
                handle = page.locator("circle.handle").first.bounding_box()
                assert handle is not None
                x, y = handle["x"] + handle["width"] / 2, handle["y"] + handle["height"] / 2
                page.mouse.move(x, y)
                page.mouse.down()
                page.evaluate(FRAME_PROBE)  # returns at once; the probe records while the pointer moves below
                start = time.perf_counter()
                i = 0
                while time.perf_counter() - start < 2.0:
                    i += 1
                    page.mouse.move(x + 40 * math.sin(i / 10), y + 40 * math.cos(i / 10))
                page.mouse.up()
                result = page.evaluate("window.__probe")
                moves = result["moves"]
                frames = [t for t in result["frames"] if moves and moves[0] <= t <= moves[-1]]
                intervals = [b - a for a, b in itertools.pairwise(frames)]
                print(f"drag mouse moves sent: {i} moves")
                print(f"drag pointer moves handled during the probe: {len(moves)} moves")
                print(f"drag frames while the pointer moved: {len(frames)} frames")
                print(f"drag p95 frame interval while the pointer moved: {percentile(intervals, 0.95):.1f} ms")
                print(f"drag long tasks: {len(result['long'])} tasks")
                browser.close()
            baseline, baseline_size = full_set_puts(base, token, view_id)
            print(f"baseline whole-set PUT p50 (the old save path): {percentile(baseline, 0.5):.1f} ms")
            print(f"baseline whole-set PUT reply size: {baseline_size} bytes")
            ratio = percentile(baseline, 0.5) / percentile(times, 0.5)
            print(f"autosave speed-up over the whole-set PUT (p50): {ratio:.0f}x")
        finally:
            server.terminate()
            server.wait(timeout=20)


if __name__ == "__main__":
    main()
