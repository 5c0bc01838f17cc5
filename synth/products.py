"""The built-in catalog of 20 demo products, drawn by code: face textures with one brand name and an EAN-13.

A box has faces front/back (width × height), left/right (depth × height) and top/bottom (width × depth); a
cylinder has a wrapped label (circumference × height) and top/bottom caps. Sizes in mm; textures at 4 px/mm.
Each brand name is printed once, on one line, at least 15 mm high (the paper's rule); regions are rectangles in
the face's texture coordinates (u right, v down, in [0, 1]).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from synth.barcodes import check_digit, draw_ean13

PX_PER_MM = 4
BOX_FACES = frozenset({"front", "back", "left", "right", "top", "bottom"})
MIN_BRAND_HEIGHT_MM = 15.0


@dataclass(frozen=True)
class Region:
    face: str
    u0: float
    v0: float
    u1: float
    v1: float

    def as_dict(self) -> dict[str, float | str]:
        return {"face": self.face, "u0": self.u0, "v0": self.v0, "u1": self.u1, "v1": self.v1}


@dataclass(frozen=True)
class DemoProduct:
    slug: str
    brand: str
    shape: str  # box | cylinder
    size_mm: dict[str, float]
    colour: tuple[int, int, int]
    accent: tuple[int, int, int]
    barcode: str
    faces: dict[str, Image.Image] = field(compare=False, repr=False)
    brand_region: Region = field(compare=False)
    barcode_region: Region = field(compare=False)


# brand, shape, size (mm): box width × depth × height, cylinder radius × height
SPECS: tuple[tuple[str, str, tuple[float, ...]], ...] = (
    ("AURORA", "box", (150, 60, 95)),
    ("BOREALIS", "box", (180, 70, 110)),
    ("COMETA", "box", (140, 80, 80)),
    ("DELTA", "box", (120, 50, 90)),
    ("EQUINOX", "box", (190, 65, 100)),
    ("FJORD", "box", (130, 90, 70)),
    ("GALAXIA", "box", (175, 55, 120)),
    ("HELIOS", "box", (160, 75, 85)),
    ("IRIS", "box", (110, 60, 75)),
    ("JUNO", "box", (125, 85, 65)),
    ("KEPLER", "box", (165, 50, 105)),
    ("LUNA", "box", (115, 70, 80)),
    ("MERIDIAN", "box", (200, 60, 90)),
    ("NOVA", "box", (135, 95, 60)),
    ("ORBIT", "cylinder", (36, 120)),
    ("POLARIS", "cylinder", (46, 110)),
    ("QUASAR", "cylinder", (42, 130)),
    ("RIGEL", "cylinder", (42, 95)),
    ("SIRIUS", "cylinder", (42, 140)),
    ("TITAN", "cylinder", (45, 100)),
)


def _font(size_px: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    try:
        return ImageFont.truetype("DejaVuSans-Bold.ttf", size_px)
    except OSError:
        return ImageFont.load_default(size_px)


def _face(
    w_mm: float, h_mm: float, colour: tuple[int, int, int], accent: tuple[int, int, int], seed: int
) -> Image.Image:
    """A face with a colour field and decorative stripes (no text)."""
    w, h = round(w_mm * PX_PER_MM), round(h_mm * PX_PER_MM)
    image = Image.new("RGB", (w, h), colour)
    draw = ImageDraw.Draw(image)
    rng = np.random.default_rng(seed)
    for _ in range(3):
        y = int(rng.integers(0, max(h - 8, 1)))
        draw.rectangle((0, y, w, y + int(rng.integers(4, 12))), fill=accent)
    return image


def _print_brand(face: Image.Image, brand: str, face_name: str) -> Region:
    """Print the brand once, centred, as tall as fits (≥ 15 mm); returns its region in texture coordinates."""
    w, h = face.size
    draw = ImageDraw.Draw(face)
    size = int(min(h * 0.6, 50 * PX_PER_MM))
    while True:
        box = draw.textbbox((0, 0), brand, font=_font(size))
        if box[2] - box[0] <= w * 0.88 or box[3] - box[1] - 2 < MIN_BRAND_HEIGHT_MM * PX_PER_MM:
            break
        size -= 2
    if box[2] - box[0] > w * 0.95:
        raise ValueError(f"{brand!r} does not fit on its {face_name} face at {MIN_BRAND_HEIGHT_MM} mm high")
    font = _font(size)
    x0, y0, x1, y1 = draw.textbbox((w / 2, h * 0.45), brand, font=font, anchor="mm")
    pad = 0.06 * (y1 - y0)
    x0, y0, x1, y1 = x0 - pad, y0 - pad, x1 + pad, y1 + pad
    draw.rectangle((x0, y0, x1, y1), fill=(250, 250, 245))
    draw.text((w / 2, h * 0.45), brand, fill=(20, 20, 30), font=font, anchor="mm")
    return Region(face_name, max(x0 / w, 0.0), max(y0 / h, 0.0), min(x1 / w, 1.0), min(y1 / h, 1.0))


def _print_barcode(face: Image.Image, code: str, face_name: str, u_centre: float = 0.5) -> Region:
    w, h = face.size
    label = draw_ean13(code, module_px=2, height_px=int(min(h * 0.5, 25 * PX_PER_MM)))
    if label.width > w * 0.9:
        label = label.resize((int(w * 0.9), label.height))
    x = int(u_centre * w - label.width / 2)
    y = int(h * 0.72 - label.height / 2)
    face.paste(label, (x, y))
    return Region(face_name, x / w, y / h, (x + label.width) / w, (y + label.height) / h)


def _palette(i: int) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    hue = (i * 0.618034) % 1.0

    def rgb(h: float, s: float, v: float) -> tuple[int, int, int]:
        k = [(n + h * 6) % 6 for n in (5, 3, 1)]
        return tuple(int(255 * (v - v * s * max(0.0, min(kk, 4 - kk, 1.0)))) for kk in k)  # type: ignore[return-value]

    return rgb(hue, 0.65, 0.85), rgb((hue + 0.5) % 1.0, 0.55, 0.6)


def demo_product(i: int) -> DemoProduct:
    """Demo product number ``i`` (0–19), drawn deterministically."""
    brand, shape, dims = SPECS[i]
    colour, accent = _palette(i)
    code = f"40{i:02d}{(i * 7919) % 100000000:08d}"
    code += check_digit(code)
    faces: dict[str, Image.Image] = {}
    if shape == "box":
        w, d, h = dims
        size = {"width": w, "depth": d, "height": h}
        for name, (fw, fh) in {
            "front": (w, h),
            "back": (w, h),
            "left": (d, h),
            "right": (d, h),
            "top": (w, d),
            "bottom": (w, d),
        }.items():
            faces[name] = _face(fw, fh, colour, accent, seed=i * 10 + len(faces))
        brand_region = _print_brand(faces["front"], brand, "front")
        barcode_region = _print_barcode(faces["back"], code, "back")
    else:
        r, h = dims
        size = {"radius": r, "height": h}
        faces["wrap"] = _face(2 * math.pi * r, h, colour, accent, seed=i * 10)
        faces["top"] = _face(2 * r, 2 * r, colour, accent, seed=i * 10 + 1)
        faces["bottom"] = _face(2 * r, 2 * r, colour, accent, seed=i * 10 + 2)
        # the brand on the first 40 % of the wrap (about 145° of the side), the barcode opposite
        wrap = faces["wrap"]
        third = wrap.crop((0, 0, int(wrap.width * 0.4), wrap.height))
        local = _print_brand(third, brand, "wrap")
        wrap.paste(third, (0, 0))
        share = third.width / wrap.width
        brand_region = Region("wrap", local.u0 * share, local.v0, local.u1 * share, local.v1)
        barcode_region = _print_barcode(wrap, code, "wrap", u_centre=0.75)
    return DemoProduct(
        f"demo-{brand.lower()}", brand, shape, size, colour, accent, code, faces, brand_region, barcode_region
    )


def demo_catalog() -> list[DemoProduct]:
    return [demo_product(i) for i in range(len(SPECS))]


def required_faces(shape: str) -> frozenset[str]:
    """The face textures a product of ``shape`` needs to be rendered (a cylinder's caps are optional)."""
    return BOX_FACES if shape == "box" else frozenset({"wrap"})


def grasp_offset(shape: str, size_mm: Mapping[str, float]) -> list[list[float]]:
    """``T_brand_grasp``: the two-finger grasp centre behind the brand name, half the object deep (mm)."""
    depth = size_mm["depth"] / 2 if shape == "box" else size_mm["radius"]
    return [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, -depth], [0.0, 0.0, 0.0, 1.0]]


def brand_height_mm(product: DemoProduct) -> float:
    """Printed height of the brand region, mm."""
    face = product.faces[product.brand_region.face]
    return (product.brand_region.v1 - product.brand_region.v0) * face.height / PX_PER_MM
