"""Uploads to a remote server through the REST API, against the real server (uvicorn): an upload whose answer is
lost is sent again and stores one view, not two; another session's view at the same index is no success; a label
the server refuses is left out; an unreachable server or a refused token is a clear error."""

from __future__ import annotations

import hashlib
from collections.abc import Collection

import httpx
import numpy as np
import pytest
from sqlalchemy import func, select

from capture.session import CapturedView
from capture.upload import RestUploader, UploadError
from labeling.png import encode_png
from labeling.records import LabelRecord
from labeling.vocabulary import LabelKind
from server.db.engine import Database
from server.db.models import Label, View
from tests.conftest import Catalog, LiveServer, Tokens

INTRINSICS = {"fx": 60.0, "fy": 60.0, "cx": 32.0, "cy": 24.0, "width": 64.0, "height": 48.0}
POSE = [[1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 390.0], [0.0, 0.0, 0.0, 1.0]]
GOOD = [[(4.0, 4.0), (40.0, 5.0), (38.0, 30.0), (6.0, 28.0)]]


class LoseAnswers(httpx.BaseTransport):
    """The real HTTP transport, except that the answers to the ``POST /views`` requests numbered in ``lose``
    (0-based) are lost after the server handled them: the client sees its connection reset."""

    def __init__(self, lose: set[int]) -> None:
        self.inner, self.lose, self.posts, self.lost = httpx.HTTPTransport(), lose, 0, 0

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        response = self.inner.handle_request(request)
        if request.method == "POST" and request.url.path == "/api/v1/views":
            number, self.posts = self.posts, self.posts + 1
            if number in self.lose:
                response.read()
                response.close()
                self.lost += 1
                raise httpx.ReadError("connection reset by peer (the answer was lost)", request=request)
        return response

    def close(self) -> None:
        self.inner.close()


def _view(index: int, seed: int = 0, labels: tuple[LabelRecord, ...] = ()) -> CapturedView:
    rng = np.random.default_rng(seed)
    colour = encode_png(rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    depth = encode_png(np.full((48, 64), 390, np.uint16))
    return CapturedView(index, POSE, INTRINSICS, colour, depth, labels, attempts=1)


def _rows(database: Database, scene_id: int) -> tuple[list[int], int]:
    with database.read_session() as session:
        indices = sorted(session.scalars(select(View.index).where(View.scene_id == scene_id)))
        labels = session.scalar(select(func.count()).select_from(Label).join(View).where(View.scene_id == scene_id))
    return indices, int(labels or 0)


def _uploader(server: LiveServer, token: str, lose: Collection[int] = ()) -> tuple[RestUploader, LoseAnswers]:
    transport = LoseAnswers(set(lose))
    return RestUploader(server.url, token, transport=transport, sleep=lambda s: None), transport


def test_a_retried_upload_after_a_lost_answer_stores_one_view(
    live_server: LiveServer, tokens: Tokens, catalog: Catalog, database: Database
) -> None:
    uploader, transport = _uploader(live_server, tokens.admin, lose={0, 1})
    with uploader:
        sink = uploader.sink(catalog.scene_id, {1: catalog.product_id})
        label = LabelRecord(LabelKind.object, 1, GOOD, 0.9)
        assert sink.write(_view(1, labels=(label,))) == 0
        missing = CapturedView(2, None, INTRINSICS, None, None, missing=True, reason="frame dropped (3 attempts)")
        assert sink.write(missing) == 0
        assert sink.write(_view(3)) == 0
    assert transport.lost == 2 and transport.posts == 5  # views 1 and 2 sent twice, view 3 once
    indices, labels = _rows(database, catalog.scene_id)
    assert indices == [0, 1, 2, 3]  # the catalog fixture's view 0, then one row each
    assert labels == 1
    with database.read_session() as session:
        row = session.scalar(select(View).where(View.scene_id == catalog.scene_id, View.index == 2))
        assert row is not None and row.missing_reason == "frame dropped (3 attempts)"
        taken = session.scalar(select(View).where(View.scene_id == catalog.scene_id, View.index == 1))
        assert taken is not None and taken.colour_blob == hashlib.sha256(_view(1).colour_png or b"").hexdigest()


def test_another_view_at_the_same_index_is_no_success(
    live_server: LiveServer, tokens: Tokens, catalog: Catalog, database: Database
) -> None:
    uploader, _ = _uploader(live_server, tokens.admin)
    with uploader:
        sink = uploader.sink(catalog.scene_id, {})
        with pytest.raises(UploadError, match=r"view 0 of remote scene .* already stored with other content"):
            sink.write(_view(0, seed=5))  # the catalog fixture's view 0 has other images
        sink.write(CapturedView(4, None, INTRINSICS, None, None, missing=True, reason="unreachable"))
        with pytest.raises(UploadError, match="view 4"):
            sink.write(CapturedView(4, None, INTRINSICS, None, None, missing=True, reason="frame dropped"))
    assert _rows(database, catalog.scene_id)[0] == [0, 4]


def test_a_label_the_server_refuses_is_left_out(
    live_server: LiveServer, tokens: Tokens, catalog: Catalog, database: Database
) -> None:
    uploader, _ = _uploader(live_server, tokens.admin)
    bad = LabelRecord(LabelKind.object, 1, [[(1.0, 1.0), (2.0, 2.0)]], 0.5)
    good = LabelRecord(LabelKind.object, 1, GOOD, 0.9)
    with uploader:
        assert uploader.sink(catalog.scene_id, {1: catalog.product_id}).write(_view(5, labels=(bad, good, bad))) == 2
    indices, labels = _rows(database, catalog.scene_id)
    assert indices == [0, 5] and labels == 1


def test_the_scene_side_finds_creates_and_lists(live_server: LiveServer, tokens: Tokens, catalog: Catalog) -> None:
    from labeling.records import ObjectRecord
    from labeling.vocabulary import BrandFacing

    uploader, _ = _uploader(live_server, tokens.admin)
    with uploader:
        assert uploader.check() == "admin"
        assert uploader.dataset("train", "real_train") == catalog.dataset_id
        new = uploader.dataset("captured", "virtual_train")
        assert new != catalog.dataset_id and uploader.dataset("captured", "virtual_train") == new
        found = uploader.scene(catalog.dataset_id, "s1")
        assert found is not None and found.scene_id == catalog.scene_id and found.objects == {1: "aurora"}
        assert uploader.scene(new, "s1") is None
        pose = np.eye(4).tolist()
        made = uploader.create_scene(new, "tote-1", "virtual", 7, [ObjectRecord("aurora", 2, pose, BrandFacing.up)])
        assert made.seed == 7 and made.objects == {2: "aurora"}
        assert uploader.product_ids(made) == {2: catalog.product_id}
        assert uploader.stored_indices(catalog.scene_id) == {0}
        with pytest.raises(UploadError, match="no products nope"):
            uploader.create_scene(new, "tote-2", "virtual", 1, [ObjectRecord("nope", 1, pose, BrandFacing.up)])
    annotator, _ = _uploader(live_server, tokens.annotator)
    with annotator, pytest.raises(UploadError, match="may not do this"):
        annotator.dataset("new-one", "real_train")


def test_an_unreachable_server_and_a_bad_token_are_clear_errors(live_server: LiveServer) -> None:
    import socket

    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    waited: list[float] = []
    with (
        RestUploader(f"http://127.0.0.1:{port}", "t", retries=2, sleep=waited.append) as uploader,
        pytest.raises(UploadError, match="no answer after 3 tries"),
    ):
        uploader.check()
    assert waited == [0.5, 1.0]  # doubling pauses between the tries
    with RestUploader(live_server.url, "tpnp_wrong") as uploader, pytest.raises(UploadError, match="refused the token"):
        uploader.check()
    with pytest.raises(UploadError, match="http"):
        RestUploader("ftp://example", "t")
