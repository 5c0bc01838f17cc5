"""Seeding a catalog the size of the paper's real training set through the service layer (for the benches).

920 scenes × 31 views = 28,520 views, of which the last 22 are "missing" (lost by the hardware, as in the paper);
28,498 object, 8,576 brand-name and 5,686 barcode labels as near-horizontal quadrilaterals.

Views get one shared solid-colour image by default (enough for the API bench, which never reads images), or with
an :class:`ImagePool` a distinct, realistic colour PNG and 16-bit depth PNG each (for benches that read images).
"""

from __future__ import annotations

import io
import logging
import random
import struct
import zlib
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from PIL import Image

from labeling.vocabulary import Environment, LabelKind, LabelStatus, ViewStatus
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import DatasetKind, Role
from server.schemas.datasets import DatasetCreate
from server.schemas.labels import LabelCreate
from server.schemas.scenes import SceneCreate
from server.schemas.users import UserCreate
from server.schemas.views import Intrinsics, ViewMeta
from server.services.datasets import create_dataset
from server.services.labels import add_label
from server.services.scenes import create_scene
from server.services.users import create_user
from server.services.views import create_view
from synth.depth_noise import sr300_depth

VIEWS_PER_SCENE = 31
PAPER = {"scenes": 920, "object": 28_498, "brandname": 8_576, "barcode": 5_686, "views": 28_520}


def colour_png() -> bytes:
    out = io.BytesIO()
    Image.new("RGB", (640, 480), (150, 130, 105)).save(out, format="PNG")
    return out.getvalue()


WIDTH, HEIGHT = 640, 480
BAND_ROWS = 16  # rows per independently compressed band of a pooled PNG
SIGNATURE = b"\x89PNG\r\n\x1a\n"
ZLIB_HEADER = b"\x78\x01"  # deflate, 32 KiB window, fastest level
ADLER_BASE = 65521


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _adler32_combine(adler1: int, adler2: int, len2: int) -> int:
    """The Adler-32 of A + B from those of A and B and B's length (zlib's ``adler32_combine``)."""
    rem = len2 % ADLER_BASE
    sum1 = adler1 & 0xFFFF
    sum2 = (rem * sum1) % ADLER_BASE
    sum1 += (adler2 & 0xFFFF) + ADLER_BASE - 1
    sum2 += ((adler1 >> 16) & 0xFFFF) + ((adler2 >> 16) & 0xFFFF) + ADLER_BASE - rem
    sum1 %= ADLER_BASE
    sum2 %= ADLER_BASE
    return sum1 | (sum2 << 16)


@dataclass(frozen=True)
class _Band:
    idat: bytes  # an IDAT chunk holding the band's deflate blocks
    adler: int  # Adler-32 of the band's filtered bytes
    length: int


class _Banded:
    """A PNG (Sub filter, as ``labeling.png``) whose rows are deflated in bands, each by a fresh compressor ending
    in a sync flush, one IDAT chunk each: any band can be replaced by another without touching the rest."""

    def __init__(self, image: NDArray[np.uint8] | NDArray[np.uint16]) -> None:
        self.dtype = np.dtype(">u2") if image.dtype == np.uint16 else np.dtype(np.uint8)
        self.channels = 1 if image.ndim == 2 else image.shape[2]
        self.bpp = self.channels * self.dtype.itemsize
        height, width = image.shape[:2]
        self.width = width
        colour_type = {1: 0, 3: 2}[self.channels]
        header = struct.pack(">IIBBBBB", width, height, 8 * self.dtype.itemsize, colour_type, 0, 0, 0)
        self.head = SIGNATURE + _chunk(b"IHDR", header) + _chunk(b"IDAT", ZLIB_HEADER)
        self.count = -(-height // BAND_ROWS)
        self.bands = [
            self.band(np.asarray(image[i * BAND_ROWS : (i + 1) * BAND_ROWS]), i == self.count - 1)
            for i in range(self.count)
        ]

    def band(self, rows: NDArray[np.generic], last: bool) -> _Band:
        data = np.ascontiguousarray(rows, dtype=self.dtype).view(np.uint8).reshape(len(rows), -1)
        filtered = np.empty((len(rows), data.shape[1] + 1), np.uint8)
        filtered[:, 0] = 1  # Sub
        filtered[:, 1 : 1 + self.bpp] = data[:, : self.bpp]
        np.subtract(data[:, self.bpp :], data[:, : -self.bpp], out=filtered[:, 1 + self.bpp :])
        raw = filtered.tobytes()
        deflate = zlib.compressobj(1, zlib.DEFLATED, -15)
        blocks = deflate.compress(raw) + deflate.flush(zlib.Z_FINISH if last else zlib.Z_SYNC_FLUSH)
        return _Band(_chunk(b"IDAT", blocks), zlib.adler32(raw), len(raw))

    def rows(self, index: int) -> NDArray[np.generic]:
        """The pixels of band ``index``, decoded back from its deflate blocks."""
        chunk = self.bands[index].idat
        raw = zlib.decompressobj(-15).decompress(chunk[8:-4])
        filtered = np.frombuffer(raw, np.uint8).reshape(-1, 1 + self.width * self.bpp)[:, 1:]
        pixels = filtered.reshape(len(filtered), self.width, self.bpp)
        data = (np.cumsum(pixels, axis=1, dtype=np.uint64) % 256).astype(np.uint8)  # undo Sub, byte by byte
        shape = (len(filtered), self.width) if self.channels == 1 else (len(filtered), self.width, self.channels)
        return np.frombuffer(data.tobytes(), self.dtype).reshape(shape).astype(self.dtype.newbyteorder("="))

    def png(self, index: int, band: _Band) -> bytes:
        """The PNG with band ``index`` replaced by ``band``."""
        bands = [band if i == index else b for i, b in enumerate(self.bands)]
        adler = bands[0].adler
        for b in bands[1:]:
            adler = _adler32_combine(adler, b.adler, b.length)
        tail = _chunk(b"IDAT", struct.pack(">I", adler)) + _chunk(b"IEND", b"")
        return b"".join([self.head, *(b.idat for b in bands), tail])


def _scene_colour(rng: np.random.Generator) -> NDArray[np.uint8]:
    """A camera-like colour view: smooth shading, a few flat-coloured products, sensor noise (PNG ≈ 440 KB)."""
    coarse = rng.uniform(40, 220, (6, 8, 3)).astype(np.float32)
    image = np.asarray(cv2.resize(coarse, (WIDTH, HEIGHT), interpolation=cv2.INTER_CUBIC), np.float32)
    for _ in range(int(rng.integers(3, 8))):
        x, y = int(rng.integers(0, WIDTH - 100)), int(rng.integers(0, HEIGHT - 100))
        w, h = (int(v) for v in rng.integers(60, 200, 2))
        image[y : y + h, x : x + w] = rng.uniform(20, 240, 3)
    return np.asarray(np.clip(image + rng.normal(0.0, 1.2, image.shape), 0, 255), np.uint8)


def _scene_depth(colour: NDArray[np.uint8], rng: np.random.Generator) -> NDArray[np.uint16]:
    """Depth (mm) of a tilted floor about 650 mm away with boxes on it, through the SR300 model (PNG ≈ 170 KB)."""
    yy, xx = np.mgrid[:HEIGHT, :WIDTH]
    depth = 650.0 + 0.1 * (xx - WIDTH / 2) + 0.05 * (yy - HEIGHT / 2)
    for _ in range(int(rng.integers(3, 8))):
        x, y = int(rng.integers(0, WIDTH - 100)), int(rng.integers(0, HEIGHT - 100))
        w, h = (int(v) for v in rng.integers(60, 200, 2))
        depth[y : y + h, x : x + w] -= rng.uniform(20, 150)
    return sr300_depth(np.round(depth).astype(np.uint16), colour, rng)


class ImagePool:
    """Distinct camera-like 640 × 480 views, cheap to make many of: ``size`` base scenes (colour PNG ≈ 440 KB,
    16-bit depth PNG ≈ 170 KB), each view's pair derived from base ``n % size`` by re-encoding one band of 16
    rows with a noise block in it and the view number written into its pixels, so every view's colour and depth
    decode to images no other view has (distinct blobs) at the base's size and entropy."""

    def __init__(self, size: int = 200, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self.colours: list[_Banded] = []
        self.depths: list[_Banded] = []
        for _ in range(size):
            colour = _scene_colour(rng)
            self.colours.append(_Banded(colour))
            self.depths.append(_Banded(_scene_depth(colour, rng)))
        self.size = size

    def _derived(self, base: _Banded, n: int, spread: int) -> bytes:
        rng = np.random.default_rng([n, base.channels])
        index = (n // self.size) % base.count
        rows = base.rows(index).astype(np.int64)
        x = int(rng.integers(0, base.width - 64))
        block = rows[:, x : x + 64]
        block += rng.integers(-spread, spread + 1, block.shape) * (block > 0)  # depth holes stay holes
        flat = rows.reshape(len(rows), -1)
        top = 65535 if base.dtype.itemsize == 2 else 255
        floor = 600 if top == 65535 else 0  # depth: a plausible 600–855 mm
        flat[0, :8] = [floor + ((n >> (8 * k)) & 0xFF) for k in range(8)]  # the view number: no two views alike
        replaced = base.band(np.clip(rows, 0, top), index == base.count - 1)
        return base.png(index, replaced)

    def colour(self, n: int) -> bytes:
        """View ``n``'s colour PNG."""
        return self._derived(self.colours[n % self.size], n, 6)

    def depth(self, n: int) -> bytes:
        """View ``n``'s 16-bit depth PNG (mm)."""
        return self._derived(self.depths[n % self.size], n, 2)


def box(rng: random.Random) -> list[list[list[float]]]:
    """A quadrilateral wider than high and nearly level, so brand names pass the ±45° criterion (as labelled)."""
    x, y = rng.uniform(20, 400), rng.uniform(20, 300)
    w, h = rng.uniform(80, 200), rng.uniform(25, 70)
    return [[[x, y], [x + w, y + 5], [x + w - 5, y + h], [x - 3, y + h - 4]]]


def seed(
    db: Database,
    blobs: BlobStore,
    scenes: int,
    status: LabelStatus = LabelStatus.draft,
    images: ImagePool | None = None,
) -> tuple[str, list[int]]:
    """Seed the catalog (``scenes`` scaled from the paper's 920); returns the admin token and brand-name label ids.

    With ``images`` every view gets its own colour and depth PNG from the pool, else all share one solid colour.
    """
    scale = scenes / PAPER["scenes"]
    counts = {k: round(PAPER[k] * scale) for k in ("object", "brandname", "barcode")}
    total_views = scenes * VIEWS_PER_SCENE
    rng = random.Random(0)
    colour = colour_png()
    intrinsics = Intrinsics(fx=615, fy=615, cx=320, cy=240)
    with db.write_session() as session:
        admin = create_user(session, UserCreate(name="bench", role=Role.admin, password="bench-password"))
        user = admin.user
        dataset = create_dataset(session, DatasetCreate(name="real-train", kind=DatasetKind.real_train))
        # The first `object` views get one object label each (and all brand names and barcodes); the views after
        # them are the missing ones (22 at full size).
        labelled = min(counts["object"], total_views)
        kinds_for_view: list[list[LabelKind]] = [[LabelKind.object] if i < labelled else [] for i in range(total_views)]
        for kind in (LabelKind.brandname, LabelKind.barcode):
            for i in rng.sample(range(labelled), counts[kind.value]):
                kinds_for_view[i].append(kind)
        brand_ids: list[int] = []
        for s in range(scenes):
            scene = create_scene(
                session,
                SceneCreate(dataset_id=dataset.id, name=f"scene-{s:04d}", environment=Environment.real),
                commit=False,
            )
            for v in range(VIEWS_PER_SCENE):
                missing = s * VIEWS_PER_SCENE + v >= labelled
                meta = ViewMeta(
                    scene_id=scene.id,
                    index=v,
                    intrinsics=intrinsics.model_copy(update={"width": 640, "height": 480}),
                    status=ViewStatus.missing if missing else ViewStatus.ok,
                )
                n = s * VIEWS_PER_SCENE + v
                if missing:
                    view = create_view(session, blobs, meta, None, commit=False)
                elif images is None:
                    view = create_view(session, blobs, meta, colour, commit=False)
                else:  # encoded here at the size given: not decoded again
                    view = create_view(
                        session,
                        blobs,
                        meta,
                        images.colour(n),
                        images.depth(n),
                        commit=False,
                        encoded_size=(WIDTH, HEIGHT),
                    )
                for kind in kinds_for_view[s * VIEWS_PER_SCENE + v]:
                    fields = LabelCreate(view_id=view.id, kind=kind, polygon=box(rng), status=status)
                    label = add_label(session, view, fields, user)
                    if kind is LabelKind.brandname:
                        brand_ids.append(label.id)
            session.commit()
            if s % 100 == 0:
                logging.info("seeded %d/%d scenes", s, scenes)
    return admin.token, brand_ids
