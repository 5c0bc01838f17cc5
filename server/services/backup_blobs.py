"""The blob files of backups: listing a store, copying with the sha256 checked, the blob list, and staging a
restore's blobs so that a failed restore leaves the target store as it was."""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from server.blobs import BlobStore, is_digest
from server.services.backup_db import BackupError

BLOB_LIST = "blobs.sha256"
BLOB_DIR = "blobs"
CHUNK_BYTES = 1 << 20


@dataclass(frozen=True)
class Blob:
    digest: str
    path: Path
    size: int  # bytes


def store_blobs(root: Path) -> list[Blob]:
    """The blob files of the store at ``root`` (``ab/cd/<digest>``), by digest; temporary and derived files (and
    anything else) are not blobs."""
    found = []
    if not root.is_dir():
        return []
    for first in sorted(os.scandir(root), key=lambda e: e.name):
        if len(first.name) != 2 or not first.is_dir(follow_symlinks=False):
            continue
        for second in sorted(os.scandir(first.path), key=lambda e: e.name):
            if len(second.name) != 2 or not second.is_dir(follow_symlinks=False):
                continue
            for entry in sorted(os.scandir(second.path), key=lambda e: e.name):
                name = entry.name
                if is_digest(name) and name[:2] == first.name and name[2:4] == second.name and entry.is_file():
                    found.append(Blob(name, Path(entry.path), entry.stat().st_size))
    return found


def copy_verified(source: Path, dest: Path, digest: str) -> int:
    """Copy ``source`` to ``dest`` (durably), checking its sha256 is ``digest``; the bytes copied."""
    hasher = hashlib.sha256()
    size = 0
    dest.parent.mkdir(parents=True, exist_ok=True)
    try:
        with source.open("rb") as src, dest.open("wb") as out:
            while chunk := src.read(CHUNK_BYTES):
                hasher.update(chunk)
                out.write(chunk)
                size += len(chunk)
            out.flush()
            os.fsync(out.fileno())
        if hasher.hexdigest() != digest:
            raise BackupError(
                f"blob {source}: its content's sha256 is {hasher.hexdigest()}, not {digest} (the file is damaged)"
            )
    except BaseException:
        dest.unlink(missing_ok=True)
        raise
    return size


def sha256_file(path: Path) -> str:
    hasher = hashlib.sha256()
    with path.open("rb") as handle:
        while chunk := handle.read(CHUNK_BYTES):
            hasher.update(chunk)
    return hasher.hexdigest()


def fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def blob_relpath(digest: str) -> str:
    return f"{BLOB_DIR}/{digest[:2]}/{digest[2:4]}/{digest}"


def read_blob_list(directory: Path, count: int) -> list[str]:
    """The digests :data:`BLOB_LIST` in ``directory`` names, checked against the ``count`` the manifest says."""
    path = directory / BLOB_LIST
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise BackupError(f"{path}: unreadable ({exc})") from None
    digests = []
    for number, line in enumerate(lines, 1):
        digest, _, rel = line.partition("  ")
        if not is_digest(digest) or rel != blob_relpath(digest):
            raise BackupError(f"{path}, line {number}: not '<sha256>  {blob_relpath('<sha256>')}'")
        digests.append(digest)
    if len(digests) != count or len(set(digests)) != len(digests):
        raise BackupError(f"{path}: lists {len(digests)} blob(s), the manifest says {count}")
    return digests


@dataclass
class Staging:
    """Blobs copied (and checked) into a hidden folder of the target store, moved into place in one go, and taken
    out again if the restore fails after that."""

    store: BlobStore
    folder: Path | None = None
    staged: list[str] = field(default_factory=list)
    placed: list[Path] = field(default_factory=list)  # files that were not in the store before

    def stage(self, source: Path, digest: str) -> int:
        if self.folder is None:
            self.store.root.mkdir(parents=True, exist_ok=True)
            self.folder = Path(tempfile.mkdtemp(prefix=".restore-", dir=self.store.root))
        size = copy_verified(source, self.folder / digest, digest)
        self.staged.append(digest)
        return size

    def place(self) -> None:
        for digest in self.staged:
            assert self.folder is not None
            target = self.store.path(digest)
            if not target.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                self.placed.append(target)
            # replacing an existing copy of the same content changes nothing (and mends a damaged one)
            (self.folder / digest).replace(target)
        self.discard_folder()

    def discard_folder(self) -> None:
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)
            self.folder = None

    def undo(self) -> None:
        self.discard_folder()
        for target in self.placed:
            target.unlink(missing_ok=True)
            for parent in (target.parent, target.parent.parent):
                try:
                    parent.rmdir()
                except OSError:
                    break
        self.placed.clear()
