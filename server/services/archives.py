"""Safe extraction of imported zip archives.

An archive is checked from its central directory before anything is written: no member may leave the target
folder (absolute paths, ``..``, drive letters, backslashes), the archive may hold at most
``Settings.max_archive_members`` files, inflate to at most ``Settings.max_archive_mb`` in all, and no member of
1 MiB or more may inflate past ``Settings.max_archive_ratio`` times its compressed size (a zip bomb's ratio is in
the hundreds or thousands; PNGs and JPEGs barely compress, JSON by 5–20×). The sizes in the directory are the
archive's own claim, so extraction counts the bytes again as they stream out and stops at the first member that
inflates past what it declared.
"""

from __future__ import annotations

import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from labeling.formats.problems import Problems
from server.settings import Settings, get_settings

MIB = 1024 * 1024
RATIO_CHECKED_FROM = MIB  # small members may compress very well (a JSON of zeros) and cannot hurt
CHUNK = MIB


@dataclass(frozen=True)
class ArchiveLimits:
    """What an imported archive may hold: bytes inflated in all, inflated / compressed ratio per member, files."""

    max_bytes: int
    max_ratio: float
    max_members: int

    @classmethod
    def from_settings(cls, settings: Settings | None = None) -> ArchiveLimits:
        settings = settings or get_settings()
        return cls(int(settings.max_archive_mb * MIB), settings.max_archive_ratio, settings.max_archive_members)


def _escapes(name: str) -> bool:
    pure = PurePosixPath(name)
    return (
        pure.is_absolute()
        or ".." in pure.parts
        or "\\" in name
        or ":" in name.split("/")[0]
        or name.startswith("/")
        or "\x00" in name
    )


def check_archive(archive: zipfile.ZipFile, where: str, limits: ArchiveLimits, problems: Problems) -> None:
    """Report every member that escapes the folder and every limit the directory says the archive passes."""
    members = archive.infolist()
    if len(members) > limits.max_members:
        problems.add(
            where,
            f"holds {len(members):,} files, more than the limit of {limits.max_members:,} "
            "(TEXTPNP_MAX_ARCHIVE_MEMBERS)",
        )
    total = 0
    for info in members:
        if _escapes(info.filename):
            problems.add(f"{where}: {info.filename}", "path escapes the target folder")
            continue
        total += info.file_size
        if info.file_size >= RATIO_CHECKED_FROM and info.file_size > limits.max_ratio * max(info.compress_size, 1):
            ratio = info.file_size / max(info.compress_size, 1)
            problems.add(
                f"{where}: {info.filename}",
                f"inflates {ratio:,.0f}× ({info.compress_size:,} → {info.file_size:,} bytes), more than the limit of "
                f"{limits.max_ratio:g}× (TEXTPNP_MAX_ARCHIVE_RATIO)",
            )
    packed = sum(info.compress_size for info in members)
    if total >= RATIO_CHECKED_FROM and total > limits.max_ratio * max(packed, 1):
        # many small members, each under the per-member check, can make a bomb too
        problems.add(
            where,
            f"inflates {total / max(packed, 1):,.0f}× in all ({packed:,} → {total:,} bytes), more than the limit of "
            f"{limits.max_ratio:g}× (TEXTPNP_MAX_ARCHIVE_RATIO)",
        )
    if total > limits.max_bytes:
        problems.add(
            where,
            f"inflates to {total / MIB:,.1f} MiB, more than the limit of {limits.max_bytes / MIB:,.0f} MiB "
            "(TEXTPNP_MAX_ARCHIVE_MB)",
        )


def extract_archive(path: Path, target: Path, limits: ArchiveLimits, problems: Problems) -> bool:
    """Extract the zip at ``path`` into ``target`` (an empty folder) within ``limits``; False after reporting
    problems (whatever was extracted then is the caller's temporary folder to remove)."""
    with zipfile.ZipFile(path) as archive:
        check_archive(archive, str(path), limits, problems)
        if problems:
            return False
        declared = sum(info.file_size for info in archive.infolist())
        free = shutil.disk_usage(target).free
        if declared > free:
            problems.add(str(path), f"inflates to {declared / MIB:,.1f} MiB but only {free / MIB:,.1f} MiB are free")
            return False
        root = target.resolve()
        for info in archive.infolist():
            out = (root / info.filename).resolve()
            if not out.is_relative_to(root):  # a folder named like a link cannot exist yet, but be sure
                problems.add(f"{path}: {info.filename}", "path escapes the target folder")
                return False
            written = 0
            try:
                if info.is_dir():
                    out.mkdir(parents=True, exist_ok=True)
                    continue
                out.parent.mkdir(parents=True, exist_ok=True)
                with archive.open(info) as source, out.open("wb") as sink:
                    while chunk := source.read(CHUNK):
                        written += len(chunk)
                        if written > info.file_size:
                            problems.add(
                                f"{path}: {info.filename}", f"inflates past the {info.file_size:,} bytes it declares"
                            )
                            return False
                        sink.write(chunk)
            except (zipfile.BadZipFile, OSError, EOFError, NotImplementedError) as exc:
                problems.add(f"{path}: {info.filename}", f"cannot be extracted ({exc})")
                return False
    return True
