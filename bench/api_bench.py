"""Catalog API at the size of the paper's real training set, over real HTTP to uvicorn (SQLite by default).

Seeds 920 scenes × 31 views = 28,520 views with 28,498 object, 8,576 brand-name and 5,686 barcode labels through
the service layer, starts ``textpnp serve`` in its own process, then measures listing a page of 100 views and
saving a label (PATCH with its revision) with 1 and 20 concurrent clients, and counts failed requests and lost
writes. Every request is checked: one that raised or answered neither 2xx nor an expected (and retried) 409 conflict
is a failed request, and a failed write is a lost write, as is one that did not land.
Targets on a 2-core machine: label save p99 ≤ 25 ms single client, view page p99 ≤ 50 ms, 0 lost writes.

    python bench/api_bench.py [--scenes 920] [--database-url URL]
"""

from __future__ import annotations

import argparse
import logging
import os
import random
import socket
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from catalog_seed import PAPER, VIEWS_PER_SCENE, box, seed

from server.blobs import BlobStore
from server.db import migrate
from server.db.engine import Database


def _percentile(samples: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(samples), q))


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _serve(env: dict[str, str], port: int) -> subprocess.Popen[bytes]:
    textpnp = Path(sys.executable).with_name("textpnp")
    proc = subprocess.Popen(
        [str(textpnp), "serve", "--port", str(port)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            httpx.get(f"http://127.0.0.1:{port}/openapi.json", timeout=1)
            return proc
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError("server did not start")


class Failures:
    """Every failed request of the run (an exception, or an answer that is not 2xx and not an expected 409), by
    kind: a failed write is a lost write (the client's edit did not land), a failed read is counted apart; and the
    writes never sent because the read they needed failed (lost too, but no request of their own)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.writes: list[str] = []
        self.reads: list[str] = []
        self.unsent: list[str] = []

    def add(self, write: bool, what: str) -> None:
        with self._lock:
            (self.writes if write else self.reads).append(what)

    def skip(self, what: str) -> None:
        with self._lock:
            self.unsent.append(what)


def _send(
    http: httpx.Client, failures: Failures, method: str, url: str, retry_409: bool = False, **kwargs: Any
) -> httpx.Response | None:
    """One request; None (and counted in ``failures``) when it raised or answered neither 2xx nor (with
    ``retry_409``) the 409 conflict the caller retries."""
    write = method != "GET"
    try:
        answer = http.request(method, url, **kwargs)
    except httpx.HTTPError as exc:
        failures.add(write, f"{method} {url}: {exc.__class__.__name__}")
        return None
    if answer.is_success or (retry_409 and answer.status_code == 409):
        return answer
    failures.add(write, f"{method} {url}: {answer.status_code}")
    return None


def bench_pages(http: httpx.Client, base: str, views: int, n: int, failures: Failures) -> list[float]:
    rng = random.Random(1)
    out = []
    for _ in range(n):
        offset = rng.randrange(0, max(views - 100, 1))
        start = time.perf_counter()
        answer = _send(
            http, failures, "GET", f"{base}/api/v1/views", params={"dataset_id": 1, "offset": offset, "limit": 100}
        )
        if answer is not None:
            out.append((time.perf_counter() - start) * 1000)
    return out


def _save_loop(
    base: str, token: str, label_ids: list[int], n: int, latencies: list[float], lost: list[int], failures: Failures
) -> None:
    """Move polygons of our own labels n times; afterwards every label must hold our last write.

    A failed save is a lost write (counted in ``failures``; the label's revision is read again and the loop goes
    on); a label whose stored polygon is not our last successful write, or cannot be read back, goes to ``lost``.
    """
    rng = random.Random(label_ids[0])
    last: dict[int, list[list[list[float]]]] = {}
    with httpx.Client(headers={"Authorization": f"Bearer {token}"}, timeout=60) as http:

        def revision(label_id: int) -> int | None:
            answer = _send(http, failures, "GET", f"{base}/api/v1/labels/{label_id}")
            return int(answer.json()["revision"]) if answer is not None else None

        revisions = {i: revision(i) for i in label_ids}
        for k in range(n):
            label_id = label_ids[k % len(label_ids)]
            polygon = box(rng)
            seen = revisions[label_id]
            if seen is None:  # its revision could not be read: the write cannot be made
                failures.skip(f"PATCH {base}/api/v1/labels/{label_id}: revision unknown")
                revisions[label_id] = revision(label_id)
                continue
            start = time.perf_counter()
            answer = _send(
                http, failures, "PATCH", f"{base}/api/v1/labels/{label_id}", json={"revision": seen, "polygon": polygon}
            )
            if answer is None:
                revisions[label_id] = revision(label_id)
                continue
            latencies.append((time.perf_counter() - start) * 1000)
            revisions[label_id] = answer.json()["revision"]
            last[label_id] = answer.json()["polygon"]
        for label_id, polygon in last.items():
            stored = _send(http, failures, "GET", f"{base}/api/v1/labels/{label_id}")
            if stored is None or stored.json()["polygon"] != polygon:
                lost.append(label_id)


def bench_contended(base: str, token: str, label_id: int, clients: int, each: int, failures: Failures) -> int:
    """Clients increment one label's instance with read-modify-write and retry on 409; returns the increments
    lost: those that did not land, or, where more, those given up after a failed request (in ``failures``)."""
    given_up: list[int] = []

    def worker(_: int) -> None:
        with httpx.Client(headers={"Authorization": f"Bearer {token}"}, timeout=60) as http:
            for _ in range(each):
                while True:
                    seen = _send(http, failures, "GET", f"{base}/api/v1/labels/{label_id}")
                    if seen is None:
                        given_up.append(1)
                        break
                    answer = _send(
                        http,
                        failures,
                        "PATCH",
                        f"{base}/api/v1/labels/{label_id}",
                        retry_409=True,
                        json={"revision": seen.json()["revision"], "instance": seen.json()["instance"] + 1},
                    )
                    if answer is None:
                        given_up.append(1)
                    if answer is None or answer.status_code != 409:
                        break

    with httpx.Client(headers={"Authorization": f"Bearer {token}"}, timeout=60) as http:
        start = http.get(f"{base}/api/v1/labels/{label_id}").raise_for_status().json()["instance"]
        with ThreadPoolExecutor(clients) as pool:
            list(pool.map(worker, range(clients)))
        end = http.get(f"{base}/api/v1/labels/{label_id}").raise_for_status().json()["instance"]
    return max(clients * each - (int(end) - int(start)), len(given_up))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=PAPER["scenes"])
    parser.add_argument("--database-url", default=None, help="default: a SQLite file in a temporary folder")
    parser.add_argument("--saves", type=int, default=400)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    print(f"cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        url = args.database_url or f"sqlite:///{tmp}/bench.db"
        migrate.upgrade(url)
        db = Database(url)
        blobs = BlobStore(Path(tmp) / "blobs")
        start = time.perf_counter()
        token, brand_ids = seed(db, blobs, args.scenes)
        db.dispose()
        views = args.scenes * VIEWS_PER_SCENE
        print(f"seeded views: {views} views")
        labels = sum(round(PAPER[k] * args.scenes / PAPER["scenes"]) for k in ("object", "brandname", "barcode"))
        print(f"seeded labels: {labels} labels")
        print(f"seeding time: {time.perf_counter() - start:.1f} s")
        port = _free_port()
        env = {
            **os.environ,
            "TEXTPNP_DATA_DIR": tmp,
            "TEXTPNP_DATABASE_URL": url,
            "TEXTPNP_BLOB_DIR": str(Path(tmp) / "blobs"),
        }
        proc = _serve(env, port)
        base = f"http://127.0.0.1:{port}"
        reads, saves, contended = Failures(), Failures(), Failures()
        try:
            with httpx.Client(headers={"Authorization": f"Bearer {token}"}, timeout=60) as http:
                bench_pages(http, base, views, 20, reads)  # warm-up
                pages = bench_pages(http, base, views, 300, reads)
            print(f"view page p50: {_percentile(pages, 50):.1f} ms")
            print(f"view page p99: {_percentile(pages, 99):.1f} ms")
            single: list[float] = []
            lost: list[int] = []
            _save_loop(base, token, brand_ids[:50], 30, [], lost, saves)  # warm-up: its writes count too
            _save_loop(base, token, brand_ids[50:100], args.saves, single, lost, saves)
            print(f"label save p50 single client: {_percentile(single, 50):.1f} ms")
            print(f"label save p99 single client: {_percentile(single, 99):.1f} ms")
            concurrent: list[float] = []
            threads = [
                threading.Thread(
                    target=_save_loop,
                    args=(base, token, brand_ids[200 + 10 * c : 210 + 10 * c], args.saves // 4, concurrent, lost),
                    kwargs={"failures": saves},
                )
                for c in range(20)
            ]
            start = time.perf_counter()
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            elapsed = time.perf_counter() - start
            print(f"label save p50 20 clients: {_percentile(concurrent, 50):.1f} ms")
            print(f"label save p99 20 clients: {_percentile(concurrent, 99):.1f} ms")
            print(f"label saves/s 20 clients: {len(concurrent) / elapsed:.0f} saves/s")
            lost_increments = bench_contended(base, token, brand_ids[0], 20, 10, contended)
            failed = [*reads.reads, *reads.writes, *saves.reads, *saves.writes, *contended.reads, *contended.writes]
            for what in failed[:10]:
                logging.warning("failed request: %s", what)
            print(f"failed requests: {len(failed)} requests")
            print(f"lost writes: {len(lost) + len(saves.writes) + len(saves.unsent) + lost_increments} writes")
        finally:
            proc.terminate()
            proc.wait(timeout=20)


if __name__ == "__main__":
    main()
