"""Content-addressed blob store: files named by their sha256 under ``<root>/ab/cd/<digest>``."""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

DIGEST_LENGTH = 64


def atomic_write(target: Path, data: bytes, *, durable: bool = True) -> None:
    """Write ``data`` to a temporary file beside ``target`` and rename it over; readers never see a part."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=".tmp-")
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            if durable:
                handle.flush()
                os.fsync(handle.fileno())
        Path(tmp_name).replace(target)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def is_digest(value: str) -> bool:
    return len(value) == DIGEST_LENGTH and all(c in "0123456789abcdef" for c in value)


class BlobStore:
    """Immutable blobs on a filesystem; identical content is stored once.

    Derived files (thumbnails) live under ``<root>/derived`` keyed by their source digest and a variant name,
    made on first request.
    """

    def __init__(self, root: Path) -> None:
        self.root = root

    def path(self, digest: str) -> Path:
        if not is_digest(digest):
            raise ValueError(f"not a sha256 hex digest: {digest!r}")
        return self.root / digest[:2] / digest[2:4] / digest

    def exists(self, digest: str) -> bool:
        return self.path(digest).is_file()

    def put(self, data: bytes) -> str:
        """Store ``data`` and return its sha256 hex digest; an identical blob is not written again."""
        digest = hashlib.sha256(data).hexdigest()
        target = self.path(digest)
        if not target.is_file():
            atomic_write(target, data)
        return digest

    def get(self, digest: str) -> bytes:
        return self.path(digest).read_bytes()

    def derived(self, digest: str, variant: str, make: Callable[[], bytes]) -> bytes:
        """The file derived from blob ``digest`` as ``variant``, made by ``make()`` the first time."""
        if not is_digest(digest):
            raise ValueError(f"not a sha256 hex digest: {digest!r}")
        target = self.root / "derived" / digest[:2] / f"{digest}.{variant}"
        if target.is_file():
            return target.read_bytes()
        data = make()
        atomic_write(target, data, durable=False)
        return data
