"""Locust users of ``bench/load_bench.py``: annotators and reviewers doing what the browser does.

Run by the bench as ``locust -f bench/load_locustfile.py --headless … --load-plan PLAN.json --load-out OUT.json``;
the plan (written by the bench) names the dataset, the people (name, role, their own views) and their password.
Every user logs in through the login form (``POST /login``, the session cookie, as the browser does; unsafe
requests carry ``Origin`` as the browser's ``fetch`` does) and then works on its own views only, so that a 409 is
an error, never an expected conflict. Requests are named by kind:

- ``grid``: the dataset page ``GET /datasets/{id}`` (server-rendered: the grid page makes no API call of its own),
  then the thumbnails above the fold (``image``), six at a time like a browser, revalidated with
  ``If-None-Match`` (the server sends ``Cache-Control: no-cache`` and an ETag, so a browser asks every time);
  reviewers' grid pages also poll ``GET /api/v1/jobs?kind=…`` (``jobs``) every 0.7 s while a job runs, as
  ``web/static/prelabel.js`` does;
- ``open``: the editor page ``GET /views/{id}/edit`` (the view is in its config), then ``GET
  /api/v1/views/{id}/colour`` (``image``) beside ``GET /api/v1/views/{id}/labels`` (``labels``), as
  ``editor.html`` and ``main.js`` load them;
- ``autosave`` (annotators): every 2 s a vertex of one label (sometimes two) moves by a pixel or two and
  ``PATCH /api/v1/views/{id}/labels`` sends ``{labels_revision, create: [], update: [{id, revision, polygon}],
  delete: []}`` as ``store.js`` builds it; the answer's revisions are adopted;
- ``accept`` (reviewers): the same PATCH with ``{id, revision, status: "accepted"}`` for one to three drafts
  every 2 s (the ``A`` key, autosaved), until the view has none;
- ``review`` (reviewers): ``POST /api/v1/views/{id}/review`` with the view's ``labels_revision``, then the
  editor reloads the labels (``labels``);
- ``login``: ``POST /login``.

Every acknowledged write is recorded (label id → polygon, revision and status as the server answered; view id →
label-set revision and review status), and so is every write sent but never answered (in flight when the test
stopped or timed out): at test stop both go to ``--load-out`` with the per-request samples of the measured window
(after spawning completed) and every failed request.
"""

from __future__ import annotations

import json
import random
import re
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import gevent  # type: ignore[import-untyped]
import gevent.pool  # type: ignore[import-untyped]
import shapely
from locust import FastHttpUser, between, events, task
from locust.env import Environment

HTML_THUMB = re.compile(r'src="/api/v1/views/(\d+)/thumbnail"')
ABOVE_THE_FOLD = 30  # thumbnails a 1080p screen shows of the grid (the rest are loading="lazy")
SAVE_EVERY_S = 2.0
JOB_POLL_S = 0.7  # prelabel.js while a job is queued or running
BROWSER_CONNECTIONS = 6


class Record:
    """What the users did, for the bench: samples, failures and the writes the server acknowledged."""

    def __init__(self) -> None:
        self.measuring = False
        self.window_start = 0.0
        self.window_end = 0.0
        self.samples: dict[str, list[float]] = defaultdict(list)
        self.requests: dict[str, int] = defaultdict(int)
        self.failures: dict[str, int] = defaultdict(int)
        self.failure_examples: list[str] = []
        self.labels: dict[int, dict[str, Any]] = {}  # label id → last acknowledged {polygon, revision, status}
        self.views: dict[int, dict[str, Any]] = {}  # view id → last acknowledged {labels_revision, review_status}
        self.label_pending: dict[int, list[dict[str, Any]]] = defaultdict(list)  # sent, never answered
        self.view_pending: dict[int, list[dict[str, Any]]] = defaultdict(list)
        self.people: dict[str, list[dict[str, Any]]] = {"annotator": [], "reviewer": []}
        self.plan: dict[str, Any] = {}
        self.out: Path | None = None
        self.written = False

    def on_request(self, name: str, response_time: float, exception: Any) -> None:
        self.requests[name] += 1
        if exception is not None:
            self.failures[name] += 1
            if len(self.failure_examples) < 200:
                self.failure_examples.append(f"{time.strftime('%H:%M:%S')} {name}: {exception}"[:400])
        if self.measuring:
            self.samples[name].append(response_time)

    def dump(self) -> None:
        if self.written or self.out is None:
            return
        self.written = True
        if self.measuring and not self.window_end:
            self.window_end = time.time()
        data = {
            "window_s": max(self.window_end - self.window_start, 0.0) if self.window_start else 0.0,
            "samples": self.samples,
            "requests": self.requests,
            "failures": self.failures,
            "failure_examples": self.failure_examples,
            "labels": {str(k): v for k, v in self.labels.items()},
            "views": {str(k): v for k, v in self.views.items()},
            "label_pending": {str(k): v for k, v in self.label_pending.items() if v},
            "view_pending": {str(k): v for k, v in self.view_pending.items() if v},
        }
        self.out.write_text(json.dumps(data))


RECORD = Record()


def _arguments(parser: Any) -> None:
    parser.add_argument("--load-plan", type=str, default="", help="the bench's plan (JSON)")
    parser.add_argument("--load-out", type=str, default="", help="where the acknowledged writes go (JSON)")


def _init(environment: Environment, **_kwargs: Any) -> None:
    options = environment.parsed_options
    if options is None or not options.load_plan:
        raise SystemExit("--load-plan PLAN.json is required (bench/load_bench.py writes it)")
    RECORD.plan = json.loads(Path(options.load_plan).read_text())
    RECORD.out = Path(options.load_out) if options.load_out else None
    for person in RECORD.plan["people"]:
        RECORD.people[person["role"]].append(person)
    Annotator.fixed_count = len(RECORD.people["annotator"])
    Reviewer.fixed_count = len(RECORD.people["reviewer"])


def _on_request(name: str, response_time: float, exception: Any = None, **_kwargs: Any) -> None:
    RECORD.on_request(name, response_time, exception)


def _spawned(**_kwargs: Any) -> None:
    RECORD.measuring = True
    RECORD.window_start = time.time()


def _stopping(**_kwargs: Any) -> None:
    if RECORD.measuring:
        RECORD.window_end = time.time()


def _stop(**_kwargs: Any) -> None:
    RECORD.dump()


def _quit(**_kwargs: Any) -> None:
    RECORD.dump()


for hook, listener in (
    (events.init_command_line_parser, _arguments),
    (events.init, _init),
    (events.request, _on_request),
    (events.spawning_complete, _spawned),
    (events.test_stopping, _stopping),
    (events.test_stop, _stop),
    (events.quitting, _quit),
):
    hook.add_listener(listener)  # type: ignore[no-untyped-call]  # locust's EventHook is unannotated


def moved(polygon: list[list[list[float]]], width: int, height: int, rng: random.Random) -> list[list[list[float]]]:
    """``polygon`` with one vertex moved by a pixel or two, inside the image, still a simple polygon (a person
    dragging a vertex does not cross an edge on purpose)."""
    for _ in range(20):
        parts = [[list(p) for p in part] for part in polygon]
        part = rng.randrange(len(parts))
        k = rng.randrange(len(parts[part]))
        dx, dy = rng.choice((-2, -1, 1, 2)), rng.choice((-2, -1, 0, 1, 2))
        x, y = parts[part][k]
        parts[part][k] = [min(max(x + dx, 0.0), float(width)), min(max(y + dy, 0.0), float(height))]
        if all(shapely.is_valid(shapely.polygons(p)) and shapely.area(shapely.polygons(p)) > 1.0 for p in parts):
            return parts
    return polygon


class Browser(FastHttpUser):
    """A person in a browser: a login session (cookie), an image cache (ETags), their own views."""

    abstract = True
    role = ""
    network_timeout = 30.0
    connection_timeout = 10.0
    concurrency = BROWSER_CONNECTIONS
    wait_time = between(1.0, 3.0)  # between work sessions

    def on_start(self) -> None:
        people = RECORD.people[self.role]
        if not people:
            raise RuntimeError(f"more {self.role} users than {self.role}s in the plan")
        self.person = people.pop(0)
        self.rng = random.Random(self.person["name"])
        self.views: list[int] = list(self.person["views"])
        self.rng.shuffle(self.views)
        self.turn = 0
        self.etags: dict[str, str] = {}
        self.dataset_id = int(RECORD.plan["dataset_id"])
        self.page_of: dict[int, int] = {int(k): v for k, v in RECORD.plan["grid_page"].items()}
        self.view_id = 0
        self.revision = 0
        self.size = (0, 0)
        self.labels: dict[int, dict[str, Any]] = {}
        gevent.sleep(self.rng.uniform(0, 2))
        self.login()

    # ---------- requests ----------

    def _origin(self) -> dict[str, str]:
        return {"Origin": str(self.host).rstrip("/")}

    def send(self, method: str, path: str, name: str, ok: tuple[int, ...] = (200,), **kwargs: Any) -> tuple[int, Any]:
        """One request, a success only when answered with one of ``ok``; returns (status, JSON body or None);
        status 0 when no answer came (connection error, timeout)."""
        with self.client.request(method, path, name=name, catch_response=True, **kwargs) as response:
            status = int(response.status_code or 0)
            if status in ok:
                response.success()
            else:
                detail = ""
                try:
                    detail = str(response.text or "")[:200]
                except Exception:  # the body itself failed to arrive
                    detail = repr(response.error) if getattr(response, "error", None) else ""
                response.failure(f"{method} {path}: {status or 'no answer'} {detail}")
            body = None
            if status in ok and "json" in (response.headers.get("content-type") or ""):
                body = response.json()
            return status, body

    def image(self, path: str) -> None:
        headers = {"If-None-Match": self.etags[path]} if path in self.etags else {}
        with self.client.get(path, name="image", headers=headers, catch_response=True) as response:
            if response.status_code in (200, 304):
                response.success()
                etag = response.headers.get("etag")
                if etag:
                    self.etags[path] = etag
            else:
                response.failure(f"GET {path}: {response.status_code or 'no answer'}")

    def login(self) -> None:
        status, _ = self.send(
            "POST",
            "/login",
            "login",
            ok=(303,),
            data={"name": self.person["name"], "password": RECORD.plan["password"], "next": "/"},
            headers=self._origin(),
            allow_redirects=False,
        )
        if status != 303:
            raise RuntimeError(f"{self.person['name']} could not log in ({status})")

    def grid(self, query: dict[str, Any]) -> list[int]:
        """The dataset page and its thumbnails above the fold; returns the views it shows."""
        with self.client.get(
            f"/datasets/{self.dataset_id}", name="grid", params=query, catch_response=True
        ) as response:
            if response.status_code != 200:
                response.failure(f"GET /datasets/{self.dataset_id}: {response.status_code or 'no answer'}")
                return []
            response.success()
            shown = [int(v) for v in HTML_THUMB.findall(response.text or "")]
        pool = gevent.pool.Pool(BROWSER_CONNECTIONS)
        for view_id in shown[:ABOVE_THE_FOLD]:
            pool.spawn(self.image, f"/api/v1/views/{view_id}/thumbnail")
        pool.join()
        return shown

    def load_labels(self) -> bool:
        status, body = self.send("GET", f"/api/v1/views/{self.view_id}/labels", "labels")
        if status != 200 or body is None:
            return False
        self.revision = int(body["labels_revision"])
        self.labels = {int(label["id"]): label for label in body["data"]}
        return True

    def open(self, view_id: int) -> bool:
        """The editor: its page, then the colour image beside the label set."""
        self.view_id = view_id
        with self.client.get(f"/views/{view_id}/edit", name="open", catch_response=True) as response:
            if response.status_code != 200:
                response.failure(f"GET /views/{view_id}/edit: {response.status_code or 'no answer'}")
                return False
            response.success()
            match = re.search(r'width="(\d+)" height="(\d+)"', response.text or "")
            self.size = (int(match.group(1)), int(match.group(2))) if match else (640, 480)
        image = gevent.spawn(self.image, f"/api/v1/views/{view_id}/colour")
        loaded = self.load_labels()
        image.join()
        return loaded

    def save(self, name: str, update: list[dict[str, Any]]) -> bool:
        """The editor's autosave of ``update`` (items as store.js builds them); adopts the answer's revisions.
        Writes sent and never answered stay recorded as in flight."""
        body = {"labels_revision": self.revision, "create": [], "update": update, "delete": []}
        flight = []
        for item in update:
            label = self.labels[item["id"]]
            state = {
                "polygon": item.get("polygon", label["polygon"]),
                "revision": item["revision"] + 1,
                "status": item.get("status", label["status"]),
            }
            RECORD.label_pending[item["id"]].append(state)
            flight.append((item["id"], state))
        view_state = {"labels_revision": self.revision + 1}
        RECORD.view_pending[self.view_id].append(view_state)
        status, answer = self.send(
            "PATCH", f"/api/v1/views/{self.view_id}/labels", name, json=body, headers=self._origin()
        )
        if status:  # answered: nothing of it is in flight any more
            for label_id, state in flight:
                RECORD.label_pending[label_id].remove(state)
            RECORD.view_pending[self.view_id].remove(view_state)
        if status != 200 or answer is None:
            gevent.sleep(1.0)  # the editor retries after 1 s; here: load the current set and go on
            self.load_labels()
            return False
        self.revision = int(answer["labels_revision"])
        view = RECORD.views.setdefault(self.view_id, {})
        view["labels_revision"] = self.revision
        for label in answer["updated"]:
            self.labels[int(label["id"])] = label
            RECORD.labels[int(label["id"])] = {
                "polygon": label["polygon"],
                "revision": label["revision"],
                "status": label["status"],
            }
        return True

    def next_view(self) -> int:
        view_id = self.views[self.turn % len(self.views)]
        self.turn += 1
        return view_id

    def every(self, seconds: float, start: float, k: int) -> None:
        """Sleep until ``start + k * seconds`` (a timer that does not drift with the requests' time)."""
        gevent.sleep(max(0.0, start + k * seconds - time.monotonic()))


class Annotator(Browser):
    """Browses to their views, opens one, drags vertices with the editor autosaving every 2 s, moves on."""

    role = "annotator"

    @task
    def work(self) -> None:
        view_id = self.next_view()
        page = self.page_of.get(view_id, 0)
        self.grid({"page": page} if page else {})
        gevent.sleep(self.rng.uniform(1.0, 4.0))
        for opened in range(self.rng.randint(1, 2)):  # one or two views, then back to the grid
            if opened:
                view_id = self.next_view()
            if not self.open(view_id):
                return
            gevent.sleep(self.rng.uniform(1.0, 3.0))
            start = time.monotonic()
            for k in range(self.rng.randint(8, 20)):
                if not self.labels:
                    break
                ids = self.rng.sample(sorted(self.labels), k=min(len(self.labels), 2 if self.rng.random() < 0.2 else 1))
                update = []
                for label_id in ids:
                    label = self.labels[label_id]
                    polygon = moved(label["polygon"], *self.size, self.rng)
                    update.append({"id": label_id, "revision": label["revision"], "polygon": polygon})
                self.save("autosave", update)
                self.every(SAVE_EVERY_S, start, k + 1)


class Reviewer(Browser):
    """Finds views with drafts in the grid, opens their own, accepts drafts a few at a time, reviews the view."""

    role = "reviewer"

    def poll_jobs(self, seconds: float) -> None:
        """The grid page's pre-labeller panel while it is open: both job kinds every 0.7 s (jobs are running)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for kind in ("prelabel-train", "prelabel-run"):
                self.send("GET", "/api/v1/jobs", "jobs", params={"kind": kind, "limit": 10})
            gevent.sleep(JOB_POLL_S)

    @task
    def work(self) -> None:
        self.grid({"state": "drafts"})
        self.poll_jobs(self.rng.uniform(2.0, 5.0))
        if not self.open(self.next_view()):
            return
        gevent.sleep(self.rng.uniform(1.0, 3.0))
        start = time.monotonic()
        k = 0
        while True:
            drafts = sorted(i for i, lb in self.labels.items() if lb["status"] == "draft" and lb["source"] != "manual")
            if not drafts:
                break
            chosen = drafts[: self.rng.randint(1, 3)]
            update = [{"id": i, "revision": self.labels[i]["revision"], "status": "accepted"} for i in chosen]
            if not self.save("accept", update):
                return
            k += 1
            self.every(SAVE_EVERY_S, start, k)
        gevent.sleep(self.rng.uniform(1.0, 3.0))
        verdict = "rejected" if self.rng.random() < 0.2 else "accepted"
        comment = "" if verdict == "accepted" else "check the outlines of the cut objects"
        # accepting bumps the label set (its drafts are accepted); rejecting leaves it
        view_state = {"labels_revision": self.revision + (verdict == "accepted"), "review_status": verdict}
        RECORD.view_pending[self.view_id].append(view_state)
        status, answer = self.send(
            "POST",
            f"/api/v1/views/{self.view_id}/review",
            "review",
            json={"status": verdict, "comment": comment, "labels_revision": self.revision},
            headers=self._origin(),
        )
        if status:
            RECORD.view_pending[self.view_id].remove(view_state)
        if status == 200 and answer is not None:
            RECORD.views[self.view_id] = {
                "labels_revision": int(answer["labels_revision"]),
                "review_status": answer["review_status"],
            }
        self.load_labels()  # the editor reloads after a review
