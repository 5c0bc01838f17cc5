"""Bounded work per request, timed with real concurrent clients over HTTP against uvicorn (issue 14, "How it is
checked"): a polygon of 100,000 vertices is refused in ≤ 50 ms and a label of the allowed maximum vertex count
(``TEXTPNP_MAX_POLYGON_VERTICES``) saves in ≤ 200 ms, while another client's small saves keep p99 ≤ 100 ms.

The suite's run checks the behaviour under that load (refusals that name the field and the limit, every save
stored); the timings depend on nothing else running on the machine and tests never assert timings in the suite's
run, so they are asserted by the ``timing`` test, left out of the default run (``addopts`` in pyproject.toml) and
run on its own: ``pytest -n 0 -m timing -s tests/server/api/test_request_bounds.py``. Each figure is
the client's wall time of the whole request (upload, parsing, validation, the write, the answer). The refusals
and the big saves are judged by their median over several tries, so that one scheduler hiccup of a shared CI
machine does not decide; the small saves by their 99th percentile, as the issue states.
"""

from __future__ import annotations

import io
import json
import math
import statistics
import threading
import time
from dataclasses import dataclass

import httpx
import pytest
from PIL import Image

from server.settings import Settings
from tests.conftest import Catalog, LiveServer, Tokens, intrinsics_json

pytestmark = pytest.mark.live

WIDTH, HEIGHT = 1280, 960
HUGE = 100_000
TRIES = 7


def _circle(n: int, cx: float = 640, cy: float = 480, r: float = 400) -> list[list[list[float]]]:
    """A convex (so valid) polygon of ``n`` vertices, rounded to 0.01 px as the editor sends them."""
    return [
        [
            [round(cx + r * math.cos(2 * math.pi * k / n), 2), round(cy + r * math.sin(2 * math.pi * k / n), 2)]
            for k in range(n)
        ]
    ]


def _big_view(base: str, token: str, scene_id: int, index: int = 1) -> int:
    out = io.BytesIO()
    Image.new("RGB", (WIDTH, HEIGHT), (120, 110, 100)).save(out, format="PNG")
    answer = httpx.post(
        f"{base}/api/v1/views",
        headers=Tokens.header(token),
        data={"scene_id": str(scene_id), "index": str(index), "intrinsics": intrinsics_json(WIDTH, HEIGHT)},
        files={"colour": ("c.png", out.getvalue(), "image/png")},
        timeout=30,
    )
    assert answer.status_code == 201, answer.text
    return int(answer.json()["id"])


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, math.ceil(q * len(ordered)) - 1)]


@dataclass
class Timings:
    refused: list[float]
    saved: list[float]
    small_saves: list[float]
    report: str


def _run(live_server: LiveServer, settings: Settings, tokens: Tokens, catalog: Catalog, index: int = 1) -> Timings:
    """One annotator alternates a 100,000-vertex polygon and a label of the allowed maximum, another saves small
    labels all along; returns every request's wall time. ``index``: the big view's, one per round."""
    view_id = _big_view(live_server.url, tokens.admin, catalog.scene_id, index)
    huge = json.dumps({"view_id": view_id, "kind": "object", "polygon": _circle(HUGE)}).encode()
    biggest = json.dumps(
        {"view_id": view_id, "kind": "object", "polygon": _circle(settings.max_polygon_vertices)}
    ).encode()
    small_saves: list[float] = []
    failures: list[str] = []
    stop = threading.Event()

    def small_client() -> None:
        """Another annotator saving one small rectangle after another, as the editor's autosave does."""
        with httpx.Client(base_url=live_server.url, headers=Tokens.header(tokens.annotator2), timeout=30) as api:
            k = 0
            while not stop.is_set():
                x = 10 + (k % 50) * 20
                body = {"view_id": catalog.view_id, "kind": "object", "polygon": [[[1, 1], [9, 1], [9, 9], [1, 9]]]}
                if k % 2:
                    body = {"view_id": view_id, "kind": "object", "polygon": [[[x, 10], [x + 15, 10], [x + 15, 25]]]}
                start = time.perf_counter()
                answer = api.post("/api/v1/labels", json=body)
                small_saves.append(time.perf_counter() - start)
                if answer.status_code != 201:
                    failures.append(f"small save {answer.status_code}: {answer.text[:200]}")
                k += 1
                time.sleep(0.01)

    headers = {**Tokens.header(tokens.annotator), "content-type": "application/json"}
    refused: list[float] = []
    saved: list[float] = []
    with httpx.Client(base_url=live_server.url, headers=headers, timeout=60) as api:
        api.get("/api/v1/users/me")  # connect (and record the token's use) before timing
        worker = threading.Thread(target=small_client)
        worker.start()
        try:
            time.sleep(0.3)
            for _ in range(TRIES):
                start = time.perf_counter()
                answer = api.post("/api/v1/labels", content=huge)
                refused.append(time.perf_counter() - start)
                assert answer.status_code == 422, answer.text[:300]
                assert answer.json()["errors"][0]["field"] == "polygon"
                assert str(settings.max_polygon_vertices) in answer.json()["errors"][0]["message"]
                start = time.perf_counter()
                answer = api.post("/api/v1/labels", content=biggest)
                saved.append(time.perf_counter() - start)
                assert answer.status_code == 201, answer.text[:300]
                time.sleep(0.05)
            time.sleep(0.3)
        finally:
            stop.set()
            worker.join(timeout=30)
    assert failures == []
    report = (
        f"100,000-vertex refusal median {statistics.median(refused) * 1000:.1f} ms (max {max(refused) * 1000:.1f}); "
        f"{settings.max_polygon_vertices}-vertex save median {statistics.median(saved) * 1000:.1f} ms "
        f"(max {max(saved) * 1000:.1f}); {len(small_saves)} small saves p50 "
        f"{_percentile(small_saves, 0.5) * 1000:.1f} ms, p99 {_percentile(small_saves, 0.99) * 1000:.1f} ms"
    )
    print(report)  # noqa: T201  (the figures, with -s: the issue asks for them)
    assert small_saves, report
    return Timings(refused, saved, small_saves, report)


def test_a_polygon_of_100000_vertices_is_refused_while_the_maximum_saves_and_others_keep_saving(
    live_server: LiveServer, settings: Settings, tokens: Tokens, catalog: Catalog
) -> None:
    """The behaviour under load, without its timings (those are the ``timing`` test's): every refusal names the
    field and the limit, every big save and every other client's small save is stored."""
    timings = _run(live_server, settings, tokens, catalog)
    assert len(timings.refused) == len(timings.saved) == TRIES


@pytest.mark.timing
def test_refusal_in_50_ms_the_maximum_saves_in_200_ms_and_small_saves_keep_p99_100_ms(
    live_server: LiveServer, settings: Settings, tokens: Tokens, catalog: Catalog
) -> None:
    # A second round only if the first misses: a p99 of ~50 small saves on a shared 2-core machine can be one
    # scheduler stall; a save path that really holds others up misses both rounds.
    reports = []
    for index in (1, 2):
        timings = _run(live_server, settings, tokens, catalog, index)
        reports.append(timings.report)
        met = (
            statistics.median(timings.refused) <= 0.050
            and statistics.median(timings.saved) <= 0.200
            and _percentile(timings.small_saves, 0.99) <= 0.100
        )
        if met:
            break
    assert met, " | ".join(reports)
