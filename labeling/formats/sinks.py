"""Where an export writes: a folder or a zip file, each made under a temporary name and renamed at the end,
so that a failed export leaves nothing behind."""

from __future__ import annotations

import os
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath
from types import TracebackType
from typing import Protocol


class Sink(Protocol):
    def write(self, path: str, data: bytes) -> None: ...


def _checked(path: str) -> str:
    pure = PurePosixPath(path)
    if pure.is_absolute() or ".." in pure.parts:
        raise ValueError(f"export path {path!r} escapes the export")
    return str(pure)


class FolderSink:
    def __init__(self, target: Path) -> None:
        if target.exists() and any(target.iterdir()):
            raise FileExistsError(f"{target} exists and is not empty")
        self.target = target
        target.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}-"))

    def write(self, path: str, data: bytes) -> None:
        out = self.tmp / _checked(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(data)

    def __enter__(self) -> FolderSink:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            return
        if self.target.exists():
            self.target.rmdir()
        self.tmp.replace(self.target)


class ZipSink:
    """A zip written to ``<target>.tmp-*`` and renamed; images are stored (already compressed), text deflated."""

    def __init__(self, target: Path) -> None:
        self.target = target
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}-")
        os.close(fd)
        self.tmp = Path(name)
        self.zip = zipfile.ZipFile(self.tmp, "w", allowZip64=True)

    def write(self, path: str, data: bytes) -> None:
        stored = path.endswith((".png", ".jpg", ".jpeg"))
        self.zip.writestr(_checked(path), data, compress_type=zipfile.ZIP_STORED if stored else zipfile.ZIP_DEFLATED)

    def __enter__(self) -> ZipSink:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.zip.close()
        if exc_type is not None:
            self.tmp.unlink(missing_ok=True)
            return
        self.tmp.replace(self.target)


def open_sink(target: Path) -> FolderSink | ZipSink:
    """A zip sink for ``*.zip`` targets, else a folder sink."""
    return ZipSink(target) if target.suffix.lower() == ".zip" else FolderSink(target)
