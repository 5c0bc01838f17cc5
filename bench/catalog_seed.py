"""Seeding a catalog the size of the paper's real training set through the service layer (for the benches).

920 scenes × 31 views = 28,520 views, of which the last 22 are "missing" (lost by the hardware, as in the paper);
28,498 object, 8,576 brand-name and 5,686 barcode labels as near-horizontal quadrilaterals.
"""

from __future__ import annotations

import io
import logging
import random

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

VIEWS_PER_SCENE = 31
PAPER = {"scenes": 920, "object": 28_498, "brandname": 8_576, "barcode": 5_686, "views": 28_520}


def colour_png() -> bytes:
    out = io.BytesIO()
    Image.new("RGB", (640, 480), (150, 130, 105)).save(out, format="PNG")
    return out.getvalue()


def box(rng: random.Random) -> list[list[list[float]]]:
    """A quadrilateral wider than high and nearly level, so brand names pass the ±45° criterion (as labelled)."""
    x, y = rng.uniform(20, 400), rng.uniform(20, 300)
    w, h = rng.uniform(80, 200), rng.uniform(25, 70)
    return [[[x, y], [x + w, y + 5], [x + w - 5, y + h], [x - 3, y + h - 4]]]


def seed(db: Database, blobs: BlobStore, scenes: int, status: LabelStatus = LabelStatus.draft) -> tuple[str, list[int]]:
    """Seed the catalog (``scenes`` scaled from the paper's 920); returns the admin token and brand-name label ids."""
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
                view = create_view(session, blobs, meta, None if missing else colour, commit=False)
                for kind in kinds_for_view[s * VIEWS_PER_SCENE + v]:
                    fields = LabelCreate(view_id=view.id, kind=kind, polygon=box(rng), status=status)
                    label = add_label(session, view, fields, user)
                    if kind is LabelKind.brandname:
                        brand_ids.append(label.id)
            session.commit()
            if s % 100 == 0:
                logging.info("seeded %d/%d scenes", s, scenes)
    return admin.token, brand_ids
