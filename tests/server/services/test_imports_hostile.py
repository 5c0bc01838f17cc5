"""Imports given hostile or failing input: zip bombs, paths leaving the folder, unsafe names, huge images, a disk
that fails part-way; and imports that let other writers in while they run."""

from __future__ import annotations

import io
import json
import sqlite3
import struct
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from sqlalchemy import func, select

from labeling.formats.problems import Problems
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Dataset, Label, Scene, User, View
from server.images import ImageError, decode_colour
from server.importer import ImportFailed, import_views
from server.services.archives import ArchiveLimits, extract_archive
from server.services.imports import WRITE_BATCH, ImportProblems, import_dataset
from tests.server.conftest import SetLimits

W, H = 64, 48
SQUARE = [[10.0, 10.0], [30.0, 10.0], [30.0, 30.0], [10.0, 30.0]]


def png(seed: int = 0, size: tuple[int, int] = (W, H)) -> bytes:
    pixels = np.random.default_rng(seed).integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)
    out = io.BytesIO()
    Image.fromarray(pixels).save(out, format="PNG")
    return out.getvalue()


def labelme(folder: Path, name: str, image_path: str, seed: int = 0) -> Path:
    """A LabelMe file ``name``.json in ``folder`` naming ``image_path``, with one object square."""
    folder.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {
        "version": "5.5.0",
        "flags": {},
        "shapes": [{"label": "object/aurora", "points": SQUARE, "group_id": 1, "shape_type": "polygon", "flags": {}}],
        "imagePath": image_path,
        "imageData": None,
        "imageHeight": H,
        "imageWidth": W,
    }
    path = folder / f"{name}.json"
    path.write_text(json.dumps(doc))
    return path


def labelme_scenes(root: Path, scenes: int, views: int) -> Path:
    for s in range(scenes):
        for v in range(views):
            (root / f"scene{s}").mkdir(parents=True, exist_ok=True)
            (root / f"scene{s}" / f"v{v:03d}.png").write_bytes(png(100 * s + v))
            labelme(root / f"scene{s}", f"v{v:03d}", f"v{v:03d}.png")
    return root


def run(database: Database, blobs: BlobStore, user: User, fmt: str, path: Path, **kw: Any) -> Any:
    with database.write_session() as session:
        return import_dataset(session, blobs, fmt, path, "imported", user, **kw)


def count(database: Database, model: type) -> int:
    with database.read_session() as session:
        return int(session.scalar(select(func.count()).select_from(model)) or 0)


def problems_of(exc: pytest.ExceptionInfo[ImportProblems]) -> list[tuple[str, str]]:
    return [(p.where, p.message) for p in exc.value.problems.items]


# --- archives ---------------------------------------------------------------------------------------------------


def test_a_zip_bomb_is_refused_before_anything_is_extracted(tmp_path: Path) -> None:
    bomb = tmp_path / "bomb.zip"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("a/v.json", b"\0" * (64 * 1024 * 1024))  # 64 MiB of zeros: about 64 KB compressed
    assert bomb.stat().st_size < 200_000
    target = tmp_path / "out"
    target.mkdir()
    problems = Problems()
    assert not extract_archive(bomb, target, ArchiveLimits(10**12, 100.0, 1000), problems)
    (where, message), whole = [(p.where, p.message) for p in problems.items]  # the member, then the archive
    assert where.endswith("bomb.zip: a/v.json") and "inflates" in message and "TEXTPNP_MAX_ARCHIVE_RATIO" in message
    assert whole[0].endswith("bomb.zip") and "in all" in whole[1]
    assert list(target.iterdir()) == []


def test_an_archive_past_the_size_or_member_limit_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "many.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as archive:
        for n in range(5):
            archive.writestr(f"s/v{n}.png", png(n))
    size = sum(len(png(n)) for n in range(5))
    for limits, variable in (
        (ArchiveLimits(size - 1, 100.0, 100), "MAX_ARCHIVE_MB"),
        (ArchiveLimits(10**9, 100.0, 4), "MAX_ARCHIVE_MEMBERS"),
    ):
        target = tmp_path / variable
        target.mkdir()
        problems = Problems()
        assert not extract_archive(path, target, limits, problems)
        assert [variable in p.message for p in problems.items] == [True]
        assert list(target.iterdir()) == []
    target = tmp_path / "fits"
    target.mkdir()
    assert extract_archive(path, target, ArchiveLimits(size, 100.0, 5), Problems())
    assert (target / "s" / "v4.png").read_bytes() == png(4)


@pytest.mark.parametrize("name", ["../escape.png", "/etc/escape.png", "C:/escape.png", "a\\..\\..\\escape.png"])
def test_members_leaving_the_folder_are_refused(tmp_path: Path, name: str) -> None:
    path = tmp_path / "evil.zip"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("ok.png", png(1))
        archive.writestr(name, png(2))
    target = tmp_path / "out"
    target.mkdir()
    problems = Problems()
    assert not extract_archive(path, target, ArchiveLimits(10**9, 100.0, 100), problems)
    assert [p.message for p in problems.items] == ["path escapes the target folder"]
    assert list(target.iterdir()) == [] and not (tmp_path / "escape.png").exists()


def test_a_member_that_inflates_past_what_it_declares_stops_the_extraction(tmp_path: Path) -> None:
    path = tmp_path / "liar.zip"
    payload = b"x" * 3_000_000
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("big.bin", payload)
    data = bytearray(path.read_bytes())
    central = data.index(b"PK\x01\x02")
    struct.pack_into("<I", data, central + 24, 1000)  # the directory now claims 1,000 bytes inflated
    path.write_bytes(bytes(data))
    target = tmp_path / "out"
    target.mkdir()
    problems = Problems()
    assert not extract_archive(path, target, ArchiveLimits(10**9, 10**6, 100), problems)
    assert len(problems.items) == 1 and problems.items[0].where.endswith("big.bin")
    written = target / "big.bin"
    assert not written.exists() or written.stat().st_size <= 1000


def test_importing_a_zip_bomb_imports_nothing(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    bomb = tmp_path / "bomb.zip"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("scene0/v.json", b" " * (32 * 1024 * 1024))
    with pytest.raises(ImportProblems) as exc:
        run(database, blobs, admin_user, "labelme", bomb)
    assert "TEXTPNP_MAX_ARCHIVE_RATIO" in str(exc.value)
    assert count(database, Dataset) == 0


# --- paths and names --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("where", ["relative", "absolute"])
def test_labelme_image_paths_may_not_leave_the_imported_folder(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path, where: str
) -> None:
    secret = tmp_path / "elsewhere" / "secret.png"
    secret.parent.mkdir()
    secret.write_bytes(png(7))
    root = tmp_path / "in"
    image_path = "../../elsewhere/secret.png" if where == "relative" else str(secret)
    json_path = labelme(root / "scene0", "v0", image_path)
    with pytest.raises(ImportProblems) as exc:
        run(database, blobs, admin_user, "labelme", root)
    ((field, message),) = problems_of(exc)
    assert field == f"{json_path}: imagePath" and "outside the imported folder" in message
    assert count(database, View) == 0 and count(database, Dataset) == 0


def test_a_link_out_of_the_folder_is_refused_too(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    secret = tmp_path / "secret.png"
    secret.write_bytes(png(7))
    root = tmp_path / "in"
    labelme(root / "scene0", "v0", "v0.png")
    (root / "scene0" / "v0.png").symlink_to(secret)
    with pytest.raises(ImportProblems, match="outside the imported folder"):
        run(database, blobs, admin_user, "labelme", root)
    assert count(database, View) == 0


@pytest.mark.parametrize("file_name", ["../secret.png", "/SECRET"])
def test_coco_file_names_may_not_leave_the_images_folder(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path, file_name: str
) -> None:
    secret = tmp_path / "secret.png"
    secret.write_bytes(png(7))
    root = tmp_path / "in"
    root.mkdir()
    doc = {
        "images": [{"id": 1, "file_name": file_name.replace("/SECRET", str(secret)), "width": W, "height": H}],
        "annotations": [],
        "categories": [{"id": 1, "name": "object/aurora"}],
    }
    (root / "instances.json").write_text(json.dumps(doc))
    with pytest.raises(ImportProblems) as exc:
        run(database, blobs, admin_user, "coco", root / "instances.json")
    ((field, message),) = problems_of(exc)
    assert field.endswith("images[id=1].file_name") and "outside the imported folder" in message
    assert count(database, View) == 0


def test_unsafe_scene_and_dataset_names_are_refused(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    root = tmp_path / "in"
    (root / "bad:name").mkdir(parents=True)
    (root / "bad:name" / "v0.png").write_bytes(png(1))
    labelme(root / "bad:name", "v0", "v0.png")
    with pytest.raises(ImportProblems) as exc:
        run(database, blobs, admin_user, "labelme", root)
    ((field, message),) = problems_of(exc)
    assert field.endswith("v0.json") and "scene name 'bad:name'" in message
    with database.write_session() as session, pytest.raises(ImportProblems, match=r"dataset: name '\.\./up'"):
        import_dataset(session, blobs, "labelme", labelme_scenes(tmp_path / "ok", 1, 1), "../up", admin_user)
    assert count(database, Dataset) == 0


# --- images -----------------------------------------------------------------------------------------------------


def _png_header_only(width: int, height: int) -> bytes:
    """A PNG whose header says ``width`` × ``height`` but whose pixel data is cut short: decoding it would fail,
    so a refusal that names the size was made from the header alone."""

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b"")
    )


def test_an_image_past_the_pixel_limit_is_refused_from_its_header(service_limits: SetLimits) -> None:
    with pytest.raises(ImageError) as exc:
        decode_colour(_png_header_only(8000, 6000))  # 48 Mpx, past the default 40 Mpx
    assert "8000 × 6000" in exc.value.message and "TEXTPNP_MAX_IMAGE_PIXELS" in exc.value.message
    service_limits(max_image_pixels=W * H - 1)
    with pytest.raises(ImageError, match="TEXTPNP_MAX_IMAGE_PIXELS"):
        decode_colour(png(1))
    service_limits(max_image_pixels=W * H)
    assert decode_colour(png(1)).width == W


# --- writing: short transactions, resumable ---------------------------------------------------------------------


@pytest.mark.sqlite_only
def test_another_writer_gets_the_database_between_import_batches(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    root = labelme_scenes(tmp_path / "in", 2, WRITE_BATCH + 3)
    path = database.url.removeprefix("sqlite:///")
    seen: list[tuple[int, int]] = []

    def progress(done: int, total: int, scene: str) -> None:
        other = sqlite3.connect(path, timeout=0.2, isolation_level=None)
        try:
            other.execute("BEGIN IMMEDIATE")  # a writer's lock, as an API request takes it
            stored = other.execute("SELECT count(*) FROM views").fetchone()[0]
            other.execute("ROLLBACK")
        finally:
            other.close()
        seen.append((done, stored))

    summary = run(database, blobs, admin_user, "labelme", root, progress=progress)
    assert summary.views == 2 * (WRITE_BATCH + 3)
    # batches of one scene, at most WRITE_BATCH views, each committed before the next starts
    assert seen == [(d, d) for d in (WRITE_BATCH, WRITE_BATCH + 3, 2 * WRITE_BATCH + 3, 2 * WRITE_BATCH + 6)]


class FailingDisk(BlobStore):
    """A blob store whose disk is full when ``fatal`` comes to be written (the hardware boundary)."""

    def __init__(self, root: Path, fatal: bytes) -> None:
        super().__init__(root)
        self.fatal = fatal

    def put(self, data: bytes) -> str:
        if data == self.fatal:
            raise OSError(28, "No space left on device")
        return super().put(data)


def test_an_import_that_fails_while_writing_keeps_whole_batches_and_resumes(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path, settings: Any
) -> None:
    root = labelme_scenes(tmp_path / "in", 2, 5)
    full = FailingDisk(settings.resolved_blob_dir, fatal=png(100 * 1 + 2))  # scene1's third image
    with pytest.raises(OSError, match="No space left"):
        run(database, blobs=full, user=admin_user, fmt="labelme", path=root)
    with database.read_session() as session:
        stored = session.execute(select(Scene.name, func.count(View.id)).join(View).group_by(Scene.name)).all()
    assert [tuple(row) for row in stored] == [("scene0", 5)]
    assert count(database, Label) == 5
    again = run(database, blobs, admin_user, "labelme", root)
    assert (again.views, again.skipped_views) == (5, 5)
    assert count(database, View) == 10 and count(database, Label) == 10


@pytest.mark.sqlite_only
def test_views_import_checks_everything_first_and_writes_in_batches(
    database: Database, blobs: BlobStore, tmp_path: Path
) -> None:
    root = tmp_path / "images"
    for s in range(2):
        (root / f"s{s}").mkdir(parents=True)
        for v in range(WRITE_BATCH + 1):
            (root / f"s{s}" / f"v{v:03d}.png").write_bytes(png(10 * s + v))
    (root / "s1" / f"v{WRITE_BATCH:03d}.png").write_bytes(b"not a png")  # the last file of all is bad
    with database.write_session() as session, pytest.raises(ImportFailed, match="not a decodable image"):
        import_views(session, blobs, root, "captured")
    assert count(database, View) == 0 and count(database, Dataset) == 0
    (root / "s1" / f"v{WRITE_BATCH:03d}.png").write_bytes(png(99))
    path = database.url.removeprefix("sqlite:///")
    locked: list[bool] = []

    def progress(done: int, total: int, name: str) -> None:
        other = sqlite3.connect(path, timeout=0.2, isolation_level=None)
        try:
            other.execute("BEGIN IMMEDIATE")
            other.execute("ROLLBACK")
            locked.append(False)
        except sqlite3.OperationalError:
            locked.append(True)
        finally:
            other.close()

    with database.write_session() as session:
        report = import_views(session, blobs, root, "captured", progress=progress)
    assert (report.views_created, report.views_skipped, report.scenes) == (2 * (WRITE_BATCH + 1), 0, 2)
    assert locked and not any(locked)
    assert count(database, View) == 2 * (WRITE_BATCH + 1)


# --- found by an attacker's review -------------------------------------------------------------------------------


def test_a_coco_zip_cannot_name_images_above_its_own_folder(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    """A zip's annotation file at its root named ``<tmp>/…`` images through the folder above the unpacked zip."""
    import tempfile

    victim = Path(tempfile.gettempdir()) / f"victim-{tmp_path.name}"
    victim.mkdir()
    try:
        (victim / "secret.png").write_bytes(png(7))
        doc = {
            "images": [{"id": 1, "file_name": f"{victim.name}/secret.png", "width": W, "height": H}],
            "annotations": [],
            "categories": [{"id": 1, "name": "object/aurora"}],
        }
        path = tmp_path / "escape.zip"
        with zipfile.ZipFile(path, "w") as archive:
            archive.writestr("ann.json", json.dumps(doc))
        with pytest.raises(ImportProblems, match=r"secret\.png not found"):
            run(database, blobs, admin_user, "coco", path)
        assert count(database, View) == 0
    finally:
        (victim / "secret.png").unlink()
        victim.rmdir()


def test_many_small_members_that_inflate_too_much_in_all_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "small-bomb.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        for n in range(20):
            archive.writestr(f"s/{n}.json", b"\0" * (1024 * 1024 - 1))  # each just under the per-member check
    target = tmp_path / "out"
    target.mkdir()
    problems = Problems()
    assert not extract_archive(path, target, ArchiveLimits(10**12, 100.0, 1000), problems)
    assert [p.where for p in problems.items] == [str(path)] and "in all" in problems.items[0].message
    assert list(target.iterdir()) == []


def test_an_archive_whose_members_clash_is_refused_with_a_message(tmp_path: Path) -> None:
    path = tmp_path / "clash.zip"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("s1", b"a file")
        archive.writestr("s1/a.json", b"{}")  # a folder where a file already is
        archive.writestr("/".join(["d" * 200] * 30) + "/x.json", b"{}")  # longer than any file system allows
    target = tmp_path / "out"
    target.mkdir()
    problems = Problems()
    assert not extract_archive(path, target, ArchiveLimits(10**9, 100.0, 100), problems)
    assert problems.items[0].where.endswith("s1/a.json") and "cannot be extracted" in problems.items[0].message


def test_a_deeply_nested_json_file_is_a_problem_not_a_crash(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    root = labelme_scenes(tmp_path / "in", 1, 1)
    (root / "scene0" / "deep.json").write_text("[" * 200_000 + "]" * 200_000)
    with pytest.raises(ImportProblems, match="nested too deeply"):
        run(database, blobs, admin_user, "labelme", root)
    assert count(database, View) == 0


@pytest.mark.sqlite_only
def test_views_import_refuses_a_link_out_of_the_folder(database: Database, blobs: BlobStore, tmp_path: Path) -> None:
    secret = tmp_path / "secret.png"
    secret.write_bytes(png(7))
    (tmp_path / "images" / "s1").mkdir(parents=True)
    (tmp_path / "images" / "s1" / "a.png").symlink_to(secret)
    with database.write_session() as session, pytest.raises(ImportFailed, match="outside the imported folder"):
        import_views(session, blobs, tmp_path / "images", "captured")
    assert count(database, View) == 0
