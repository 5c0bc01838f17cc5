"""Real concurrent clients over HTTP against uvicorn: contended updates, deletions and reviews of one view end
with a history whose revisions strictly increase per label and in which every write was made against the revision
its author saw (on SQLite and on PostgreSQL)."""

from __future__ import annotations

import random
import threading
from collections import Counter
from dataclasses import dataclass, field
from itertools import pairwise

import httpx

from tests.conftest import Catalog, LiveServer, Tokens
from tests.server.api.test_labels import tilted

CLIENTS = 20
OPERATIONS = 50
LABELS = 8


@dataclass
class Outcome:
    done: list[tuple[str, str, int, int]] = field(default_factory=list)  # user, action, label id, seen revision
    reviews: int = 0
    conflicts: int = 0
    errors: list[str] = field(default_factory=list)


def _client(base: str, token: str) -> httpx.Client:
    return httpx.Client(base_url=base, headers={"Authorization": f"Bearer {token}"}, timeout=30)


def test_contended_writes_apply_only_against_seen_revisions(
    live_server: LiveServer, tokens: Tokens, catalog: Catalog
) -> None:
    users = [("anna", tokens.annotator), ("otto", tokens.annotator2), ("rita", tokens.reviewer)]
    with _client(live_server.url, tokens.annotator) as setup:
        for i in range(LABELS):
            answer = setup.post(
                "/api/v1/labels",
                json={"view_id": catalog.view_id, "kind": "object", "polygon": tilted(i * 5.0), "instance": i},
            )
            assert answer.status_code == 201, answer.text
    outcome = Outcome()
    lock = threading.Lock()
    start = threading.Barrier(CLIENTS)

    def work(n: int) -> None:
        name, token = users[n % len(users)]
        rng = random.Random(n)
        with _client(live_server.url, token) as api:
            start.wait()
            for _ in range(OPERATIONS):
                labels = api.get(f"/api/v1/views/{catalog.view_id}/labels").json()
                if name == "rita" and rng.random() < 0.5:
                    seen = labels["labels_revision"]
                    r = api.post(
                        f"/api/v1/views/{catalog.view_id}/review", json={"status": "accepted", "labels_revision": seen}
                    )
                    with lock:
                        if r.status_code == 200:
                            outcome.reviews += 1
                        elif r.status_code == 409:
                            outcome.conflicts += 1
                        else:
                            outcome.errors.append(f"review {r.status_code} {r.text[:200]}")
                    continue
                if not labels["data"]:
                    api.post(
                        "/api/v1/labels", json={"view_id": catalog.view_id, "kind": "object", "polygon": tilted(3)}
                    )
                    continue
                target = rng.choice(labels["data"])
                seen = target["revision"]
                if rng.random() < 0.2:
                    r = api.delete(f"/api/v1/labels/{target['id']}", params={"revision": seen})
                    action = "delete"
                    if r.status_code == 200:
                        api.post(
                            "/api/v1/labels", json={"view_id": catalog.view_id, "kind": "object", "polygon": tilted(7)}
                        )
                else:
                    instance = rng.randrange(1, 10_000)
                    if instance == target["instance"]:  # the same value is no change: 200 and no new revision
                        instance = instance % 9_999 + 1
                    r = api.patch(f"/api/v1/labels/{target['id']}", json={"revision": seen, "instance": instance})
                    action = "update"
                with lock:
                    if r.status_code == 200:
                        outcome.done.append((name, action, target["id"], seen))
                    elif r.status_code in (404, 409):
                        outcome.conflicts += 1
                    else:
                        outcome.errors.append(f"{action} {r.status_code} {r.text[:200]}")

    threads = [threading.Thread(target=work, args=(n,)) for n in range(CLIENTS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=600)
    assert not outcome.errors, outcome.errors[:5]
    assert len(outcome.done) > 50 and outcome.conflicts > 0  # really contended, and still progressing

    with _client(live_server.url, tokens.admin) as api:
        ids = {label_id for _, _, label_id, _ in outcome.done}
        history = {label_id: api.get(f"/api/v1/labels/{label_id}/history").json() for label_id in ids}
    entries: Counter[tuple[int, int, str, str]] = Counter()
    for label_id, entries_of_label in history.items():
        revisions = [h["revision"] for h in entries_of_label]
        assert revisions == sorted(set(revisions)), (label_id, revisions)  # strictly increasing, none shared
        assert revisions[0] == 1 and all(b == a + 1 for a, b in pairwise(revisions))
        for h in entries_of_label:
            entries[(label_id, h["revision"], h["action"], h["author"])] += 1
    for name, action, label_id, seen in outcome.done:  # each write landed on exactly the revision its author saw
        assert entries[(label_id, seen + 1, action, name)] >= 1, (name, action, label_id, seen)
    claimed = Counter((label_id, seen + 1, action, name) for name, action, label_id, seen in outcome.done)
    annotators = {k: v for k, v in entries.items() if k[2] != "create" and k[3] in ("anna", "otto")}
    assert annotators == {k: v for k, v in claimed.items() if k[3] in ("anna", "otto")}
