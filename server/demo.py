"""The demo dataset of ``textpnp demo``: drawn tote views with boxes and brand names, imported and labelled.

Until the synthetic generator lands, views are drawn with Pillow: a tote floor 700 mm below the camera, a few
boxes seen straight down, each with its brand name printed once on the top face; depth in mm is exact for
this flat geometry, and the object and brand-name polygons are known, so they are stored as synthetic drafts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont
from sqlalchemy import select
from sqlalchemy.orm import Session

from server.blobs import BlobStore
from server.db.enums import DatasetKind, LabelKind, LabelSource, ProductShape, Role
from server.db.models import Label, Product, Scene, User, View
from server.importer import ImportReport, import_views
from server.schemas.labels import LabelCreate
from server.schemas.products import ProductCreate
from server.schemas.users import UserCreate, UserUpdate
from server.services.labels import create_label
from server.services.products import create_product
from server.services.security import new_password
from server.services.users import create_user, issue_api_token, update_user

WIDTH, HEIGHT = 640, 480
FLOOR_MM = 700
DEMO_DATASET = "demo"
DEMO_PRODUCTS = (
    ("demo-aurora", "AURORA", (240, 200, 60), (90, 160, 40)),
    ("demo-borealis", "BOREALIS", (60, 130, 220), (120, 240, 200)),
    ("demo-cometa", "COMETA", (220, 70, 80), (150, 110, 45)),
)


@dataclass(frozen=True)
class DemoBox:
    slug: str
    brand: str
    colour: tuple[int, int, int]
    cx: float
    cy: float
    w: float
    h: float
    angle_deg: float
    height_mm: int

    def corners(self, w: float, h: float) -> list[tuple[float, float]]:
        """Corners of a w × h rectangle centred on the box, rotated by ``angle_deg`` (counter-clockwise on screen)."""
        t = math.radians(self.angle_deg)
        ux, uy, vx, vy = math.cos(t), -math.sin(t), math.sin(t), math.cos(t)
        return [
            (self.cx + sx * w / 2 * ux + sy * h / 2 * vx, self.cy + sx * w / 2 * uy + sy * h / 2 * vy)
            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]


def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    try:
        return ImageFont.truetype("DejaVuSans-Bold.ttf", size)
    except OSError:
        return ImageFont.load_default(size)


def _draw_view(boxes: list[DemoBox], rng: np.random.Generator) -> tuple[Image.Image, Image.Image]:
    shade = int(rng.integers(150, 180))
    colour = Image.new("RGB", (WIDTH, HEIGHT), (shade, shade - 20, shade - 45))
    depth = Image.new("I", (WIDTH, HEIGHT), FLOOR_MM)
    draw, depth_draw = ImageDraw.Draw(colour), ImageDraw.Draw(depth)
    for box in boxes:
        draw.polygon(box.corners(box.w, box.h), fill=box.colour, outline=(40, 40, 40))
        depth_draw.polygon(box.corners(box.w, box.h), fill=FLOOR_MM - box.height_mm)
        text_w, text_h = box.w * 0.8, box.h * 0.35
        label = Image.new("RGBA", (int(text_w), int(text_h)), (255, 255, 255, 255))
        ImageDraw.Draw(label).text(
            (text_w / 2, text_h / 2),
            box.brand,
            fill=(20, 20, 20, 255),
            font=_font(int(text_h * 0.6)),
            anchor="mm",
        )
        rotated = label.rotate(box.angle_deg, expand=True, resample=Image.Resampling.BICUBIC)
        colour.paste(rotated, (int(box.cx - rotated.width / 2), int(box.cy - rotated.height / 2)), rotated)
    return colour, depth.convert("I;16")


def _scene_boxes(rng: np.random.Generator, products: list[tuple[str, str, tuple[int, int, int]]]) -> list[DemoBox]:
    boxes = []
    for i, (slug, brand, rgb) in enumerate(products):
        boxes.append(
            DemoBox(
                slug=slug,
                brand=brand,
                colour=rgb,
                cx=160.0 + 160 * i + float(rng.uniform(-20, 20)),
                cy=240.0 + float(rng.uniform(-80, 80)),
                w=float(rng.uniform(130, 150)),
                h=float(rng.uniform(70, 90)),
                angle_deg=float(rng.uniform(-70, 70)),
                height_mm=int(rng.integers(40, 120)),
            )
        )
    return boxes


def draw_demo_images(folder: Path, scenes: int, views: int, seed: int) -> dict[tuple[str, int], list[DemoBox]]:
    """Write ``scenes`` sub-folders of ``views`` colour + depth PNGs; returns the boxes of each view."""
    rng = np.random.default_rng(seed)
    layout: dict[tuple[str, int], list[DemoBox]] = {}
    for s in range(scenes):
        scene_dir = folder / f"scene-{s:03d}"
        scene_dir.mkdir(parents=True, exist_ok=True)
        products = [(slug, brand, rgb) for slug, brand, rgb, _ in DEMO_PRODUCTS]
        order = rng.permutation(len(products))
        chosen = [products[i] for i in order[: 2 + s % 2]]
        for v in range(views):
            boxes = _scene_boxes(rng, chosen)
            colour, depth = _draw_view(boxes, rng)
            colour.save(scene_dir / f"view-{v:02d}.png")
            depth.save(scene_dir / f"view-{v:02d}_depth.png")
            layout[(scene_dir.name, v)] = boxes
    return layout


def _ensure_products(session: Session) -> dict[str, int]:
    ids = {}
    for slug, brand, _, _ in DEMO_PRODUCTS:
        product = session.scalar(select(Product).where(Product.slug == slug))
        if product is None:
            product = create_product(
                session,
                ProductCreate(
                    slug=slug,
                    shape=ProductShape.box,
                    brand_text=brand,
                    size_mm={"width": 140.0, "depth": 80.0, "height": 80.0},
                    brand_region={"face": "top", "u0": 0.1, "v0": 0.33, "u1": 0.9, "v1": 0.67},
                ),
            )
        ids[slug] = product.id
    return ids


def ensure_admin(session: Session, name: str = "admin") -> tuple[str, str]:
    """Create the demo admin, or give an existing one a fresh password; returns (password, API token)."""
    user = session.scalar(select(User).where(User.name == name))
    if user is None:
        created = create_user(session, UserCreate(name=name, role=Role.admin))
        return created.password, created.token
    password = new_password()
    update_user(session, user.id, UserUpdate(password=password, active=True))
    return password, issue_api_token(session, user, "demo")


def build_demo(
    session: Session, blobs: BlobStore, work_dir: Path, scenes: int = 3, views: int = 4, seed: int = 7
) -> ImportReport:
    """Draw, import and label the demo dataset; a second run finds it there and adds nothing."""
    layout = draw_demo_images(work_dir, scenes, views, seed)
    report = import_views(session, blobs, work_dir, DEMO_DATASET, kind=DatasetKind.other)
    product_ids = _ensure_products(session)
    admin = session.scalar(select(User).where(User.role == Role.admin).order_by(User.id))
    if admin is None:
        raise RuntimeError("create an admin before building the demo")
    rows = session.execute(
        select(View.id, View.index, Scene.name)
        .join(Scene, Scene.id == View.scene_id)
        .where(Scene.dataset_id == report.dataset_id)
    ).all()
    for view_id, index, scene_name in rows:
        if session.scalar(select(Label.id).where(Label.view_id == view_id).limit(1)) is not None:
            continue
        for instance, box in enumerate(layout.get((scene_name, index), []), start=1):
            for kind, corners in (
                (LabelKind.object, box.corners(box.w, box.h)),
                (LabelKind.brandname, box.corners(box.w * 0.8, box.h * 0.35)),
            ):
                polygon = [[[min(max(x, 0.0), WIDTH), min(max(y, 0.0), HEIGHT)] for x, y in corners]]
                create_label(
                    session,
                    LabelCreate(
                        view_id=view_id,
                        kind=kind,
                        product_id=product_ids[box.slug],
                        instance=instance,
                        polygon=polygon,
                        source=LabelSource.synthetic,
                        visible_fraction=1.0,
                    ),
                    admin,
                )
    return report
