"""Uploads to a remote textpnp server through its REST API (``/api/v1``): the sink a capture session writes into
when its views go to another machine (``textpnp capture run --server URL --token T``).

Retries and idempotence: a request that got no answer (connection refused or reset, a timeout, a lost response)
or a 429/5xx answer is sent again, up to ``retries`` more times with doubling pauses. ``POST /views`` stores a view
and its labels in one transaction and refuses a second view at the same (scene, index) with 409; so when a retried
upload answers 409 the uploader reads the stored view and accepts it as its own upload when it is: the same
status and reason for a missing view; for a taken one, the server's digest of the colour image (the ETag of
``GET /views/{id}/colour``) equal to the sha256 of the PNG sent. A retried upload after a lost answer thus stores
one view, not two, and a 409 for another view is an error, never silently taken as done.

Units: what the API takes (mm, px; ``T_world_cam`` row-major 4 × 4).
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import httpx

from capture.session import CapturedView
from labeling.records import LabelRecord, ObjectRecord
from labeling.vocabulary import LabelSource, LabelStatus

log = logging.getLogger(__name__)
RETRY_STATUS = frozenset({429, 500, 502, 503, 504})
PAGE = 1000  # the API's largest page


class UploadError(Exception):
    """The remote server refused a request, or could not be reached after the retries."""


@dataclass(frozen=True)
class RemoteScene:
    """A scene on the remote server: ids, environment, seed, and its objects (instance → product slug)."""

    dataset_id: int
    scene_id: int
    environment: str
    seed: int | None
    objects: dict[int, str]


def _message(response: httpx.Response) -> str:
    try:
        body = response.json()
    except ValueError:
        return response.text[:200]
    errors = body.get("errors") if isinstance(body, dict) else None
    if errors:
        return "; ".join(f"{e.get('field')}: {e.get('message')}" for e in errors)
    return str(body.get("detail", body)) if isinstance(body, dict) else str(body)


class RestUploader:
    """A client of one remote server, authenticated by an API token (``Authorization: Bearer``).

    ``transport``: an httpx transport (tests put one in front of the real one); ``sleep``: how pauses between
    retries are taken (seconds)."""

    def __init__(
        self,
        url: str,
        token: str,
        *,
        retries: int = 4,
        backoff_s: float = 0.5,
        timeout_s: float = 30.0,
        transport: httpx.BaseTransport | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        try:
            parsed = httpx.URL(url)
        except (httpx.InvalidURL, TypeError):
            parsed = None
        if parsed is None or parsed.scheme not in ("http", "https") or not parsed.host:
            raise UploadError(f"--server: expected an http:// or https:// URL with a host, got {url!r}")
        if retries < 0:
            raise ValueError(f"retries: must be at least 0, got {retries}")
        self.url = url.rstrip("/")
        self.retries, self.backoff_s, self._sleep = retries, backoff_s, sleep
        self._client = httpx.Client(
            base_url=self.url + "/api/v1",
            headers={"Authorization": f"Bearer {token}"},
            timeout=timeout_s,
            transport=transport,
        )
        self._slugs: dict[int, str] | None = None

    def close(self) -> None:
        self._client.close()

    def __enter__(self) -> RestUploader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        """Send a request, again after no answer or a 429/5xx one; returns the last answer (any status)."""
        pause = self.backoff_s
        for attempt in range(self.retries + 1):
            last = attempt == self.retries
            try:
                response = self._client.request(method, path, **kwargs)
            except httpx.TransportError as exc:
                if last:
                    raise UploadError(
                        f"{method} {self.url}/api/v1{path}: no answer after {attempt + 1} tries ({exc})"
                    ) from exc
                log.warning("%s %s: %s; trying again in %.1f s", method, path, exc or type(exc).__name__, pause)
            else:
                if response.status_code not in RETRY_STATUS or last:
                    return response
                log.warning("%s %s: %d; trying again in %.1f s", method, path, response.status_code, pause)
            self._sleep(pause)
            pause *= 2
        raise AssertionError("unreachable")

    def checked(self, response: httpx.Response, what: str) -> Any:
        """The answer's JSON, or :class:`UploadError` naming ``what`` was refused and why."""
        if response.status_code == 401:
            raise UploadError(f"{self.url}: the server refused the token (401)")
        if response.status_code == 403:
            raise UploadError(f"{what}: the token's user may not do this (403): {_message(response)}")
        if response.status_code >= 400:
            raise UploadError(f"{what}: {response.status_code} {_message(response)}")
        return response.json() if response.content else None

    def _pages(self, path: str, params: dict[str, Any], what: str) -> Iterator[dict[str, Any]]:
        offset = 0
        while True:
            page = self.checked(self.request("GET", path, params={**params, "offset": offset, "limit": PAGE}), what)
            yield from page["data"]
            offset += len(page["data"])
            if not page["data"] or offset >= page["count"]:
                return

    def check(self) -> str:
        """The token's user name; :class:`UploadError` when the server cannot be reached or refuses the token."""
        return str(self.checked(self.request("GET", "/users/me"), "who am I")["name"])

    def dataset(self, name: str, kind: str) -> int:
        """The id of dataset ``name``, created (kind ``kind``; needs an admin's token) when missing."""
        for d in self._pages("/datasets", {}, "list datasets"):
            if d["name"] == name:
                return int(d["id"])
        created = self.checked(self.request("POST", "/datasets", json={"name": name, "kind": kind}), "create dataset")
        return int(created["id"])

    def _slug_of(self) -> dict[int, str]:
        if self._slugs is None:
            self._slugs = {int(p["id"]): p["slug"] for p in self._pages("/products", {}, "list products")}
        return self._slugs

    def _remote(self, scene: dict[str, Any]) -> RemoteScene:
        slugs = self._slug_of()
        objects = {int(o["instance"]): slugs.get(int(o["product_id"]), "?") for o in scene["objects"]}
        return RemoteScene(int(scene["dataset_id"]), int(scene["id"]), scene["environment"], scene["seed"], objects)

    def scene(self, dataset_id: int, name: str) -> RemoteScene | None:
        for s in self._pages("/scenes", {"dataset_id": dataset_id}, "list scenes"):
            if s["name"] == name:
                return self._remote(s)
        return None

    def create_scene(
        self, dataset_id: int, name: str, environment: str, seed: int | None, objects: Sequence[ObjectRecord]
    ) -> RemoteScene:
        """Create a scene with its objects; their products are found on the server by slug."""
        ids = {slug: pid for pid, slug in self._slug_of().items()}
        lost = sorted({o.product for o in objects} - set(ids))
        if lost:
            raise UploadError(f"{self.url} has no products {', '.join(lost)} (the scene's objects)")
        body = {
            "dataset_id": dataset_id,
            "name": name,
            "environment": environment,
            "seed": seed,
            "objects": [
                {
                    "product_id": ids[o.product],
                    "instance": o.instance,
                    "T_world_obj": o.T_world_obj,
                    "brand_facing": o.brand_facing.value,
                }
                for o in objects
            ],
        }
        return self._remote(self.checked(self.request("POST", "/scenes", json=body), "create scene"))

    def product_ids(self, scene: RemoteScene) -> dict[int, int]:
        """instance → the remote product id, for the labels of the scene's views."""
        ids = {slug: pid for pid, slug in self._slug_of().items()}
        return {instance: ids[slug] for instance, slug in scene.objects.items() if slug in ids}

    def stored_views(self, scene_id: int) -> dict[int, dict[str, Any]]:
        """The scene's stored views by index."""
        return {int(v["index"]): v for v in self._pages("/views", {"scene_id": scene_id}, "list views")}

    def stored_indices(self, scene_id: int) -> set[int]:
        return set(self.stored_views(scene_id))

    def sink(self, scene_id: int, product_of: dict[int, int]) -> RestSink:
        return RestSink(self, scene_id, product_of)


def label_json(label: LabelRecord, product_of: dict[int, int]) -> dict[str, Any]:
    """A simulated view's label as ``POST /views`` takes it: a draft of source synthetic (as the embedded catalog
    stores them, see ``server.services.synthetic``)."""
    return {
        "kind": label.kind.value,
        "product_id": product_of.get(label.instance),
        "instance": label.instance,
        "polygon": label.parts,
        "source": LabelSource.synthetic.value,
        "status": LabelStatus.draft.value,
        "visible_fraction": None if label.visible_fraction is None else round(label.visible_fraction, 4),
        "reading_deg": None if label.reading_deg is None else round(label.reading_deg, 3),
    }


class RestSink:
    """A :class:`~capture.session.ViewSink` that uploads each view with its labels to one remote scene."""

    def __init__(self, uploader: RestUploader, scene_id: int, product_of: dict[int, int]) -> None:
        self.uploader, self.scene_id, self.product_of = uploader, scene_id, product_of

    def write(self, view: CapturedView) -> int:
        """Upload one view; a label the server refuses is left out (logged) and the rest sent again. Returns how
        many labels were left out."""
        labels = [label_json(label, self.product_of) for label in view.labels]
        refused = 0
        while True:
            response = self.uploader.request("POST", "/views", **self._form(view, labels))
            if response.status_code == 201:
                return refused
            if response.status_code == 409:
                self._check_stored(view)
                return refused
            index = self._refused_label(response, len(labels))
            if index is None:
                self.uploader.checked(response, f"upload view {view.index}")
                raise UploadError(f"upload view {view.index}: unexpected answer {response.status_code}")
            log.warning("view %d: a label left out: %s", view.index, _message(response))
            del labels[index]
            refused += 1

    def _form(self, view: CapturedView, labels: list[dict[str, Any]]) -> dict[str, Any]:
        data: dict[str, Any] = {
            "scene_id": str(self.scene_id),
            "index": str(view.index),
            "intrinsics": json.dumps(view.intrinsics),
            "status": "missing" if view.missing else "ok",
        }
        if view.T_world_cam is not None:
            data["T_world_cam"] = json.dumps(view.T_world_cam)
        if view.missing:
            data["missing_reason"] = (view.reason or "")[:500]
        if labels:
            data["labels"] = json.dumps(labels)
        files = {}
        if view.colour_png is not None:
            files["colour"] = ("colour.png", view.colour_png, "image/png")
        if view.depth_png is not None:
            files["depth"] = ("depth.png", view.depth_png, "image/png")
        return {"data": data, "files": files or None}

    @staticmethod
    def _refused_label(response: httpx.Response, count: int) -> int | None:
        """The index of the label a 422 names (``labels[i]…``), None when it names no label."""
        if response.status_code != 422:
            return None
        try:
            errors = response.json().get("errors") or []
        except ValueError:
            return None
        for error in errors:
            field = str(error.get("field", ""))
            if field.startswith("labels["):
                try:
                    index = int(field[len("labels[") : field.index("]")])
                except ValueError:
                    return None
                return index if 0 <= index < count else None
        return None

    def _check_stored(self, view: CapturedView) -> None:
        """After a 409: accept the stored view as this upload's when it is (see the module's docstring)."""
        stored = self.uploader.stored_views(self.scene_id).get(view.index)
        if stored is None:
            raise UploadError(f"view {view.index}: the server answered 409 but holds no such view")
        if view.missing:
            same = stored["status"] == "missing" and (stored.get("missing_reason") or "") == (view.reason or "")[:500]
        else:
            assert view.colour_png is not None
            digest = hashlib.sha256(view.colour_png).hexdigest()
            answer = self.uploader.request(
                "GET", f"/views/{stored['id']}/colour", headers={"If-None-Match": f'"{digest}"'}
            )
            same = stored["status"] == "ok" and answer.status_code == 304
        if not same:
            raise UploadError(
                f"view {view.index} of remote scene {self.scene_id} is already stored with other content "
                "(another session's?)"
            )
        log.info("view %d: already stored by an earlier try whose answer was lost", view.index)
