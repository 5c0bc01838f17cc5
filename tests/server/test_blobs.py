from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from server.blobs import BlobStore


def test_put_is_content_addressed_and_stored_once(tmp_path: Path) -> None:
    store = BlobStore(tmp_path)
    digest = store.put(b"hello")
    assert digest == hashlib.sha256(b"hello").hexdigest()
    assert store.put(b"hello") == digest
    assert store.get(digest) == b"hello"
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert files == [store.path(digest)]


def test_no_temporary_files_left_behind(tmp_path: Path) -> None:
    store = BlobStore(tmp_path)
    for i in range(5):
        store.put(bytes([i]) * 100)
    assert not [p for p in tmp_path.rglob(".tmp-*")]


def test_rejects_paths_that_are_not_digests(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="sha256"):
        BlobStore(tmp_path).path("../../etc/passwd")


def test_derived_is_made_once(tmp_path: Path) -> None:
    store = BlobStore(tmp_path)
    digest = store.put(b"image")
    calls: list[int] = []

    def make() -> bytes:
        calls.append(1)
        return b"thumb"

    assert store.derived(digest, "t.jpg", make) == b"thumb"
    assert store.derived(digest, "t.jpg", make) == b"thumb"
    assert calls == [1]
