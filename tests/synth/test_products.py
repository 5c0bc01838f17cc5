from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from synth.barcodes import ean13_modules
from synth.products import MIN_BRAND_HEIGHT_MM, PX_PER_MM, SPECS, brand_height_mm, demo_catalog


@pytest.fixture(scope="module")
def catalog():  # type: ignore[no-untyped-def]
    return demo_catalog()


def test_twenty_distinct_products_with_valid_barcodes(catalog) -> None:  # type: ignore[no-untyped-def]
    assert len(catalog) == 20 == len(SPECS)
    assert len({p.brand for p in catalog}) == 20 and len({p.slug for p in catalog}) == 20
    assert {p.shape for p in catalog} == {"box", "cylinder"}
    for p in catalog:
        assert len(ean13_modules(p.barcode)) == 95  # raises on a bad check digit


def test_brand_names_are_at_least_15_mm_high_and_inside_their_face(catalog) -> None:  # type: ignore[no-untyped-def]
    for p in catalog:
        r = p.brand_region
        assert brand_height_mm(p) >= MIN_BRAND_HEIGHT_MM, p.slug
        assert 0 <= r.u0 < r.u1 <= 1 and 0 <= r.v0 < r.v1 <= 1
        assert r.face == ("front" if p.shape == "box" else "wrap")
        face = p.faces[r.face]
        w_mm = (r.u1 - r.u0) * face.width / PX_PER_MM
        assert w_mm > brand_height_mm(p)  # one line: wider than high


def test_face_sizes_follow_the_product_size(catalog) -> None:  # type: ignore[no-untyped-def]
    box = next(p for p in catalog if p.shape == "box")
    assert box.faces["front"].size == (
        round(box.size_mm["width"] * PX_PER_MM),
        round(box.size_mm["height"] * PX_PER_MM),
    )
    assert box.faces["top"].size == (round(box.size_mm["width"] * PX_PER_MM), round(box.size_mm["depth"] * PX_PER_MM))
    can = next(p for p in catalog if p.shape == "cylinder")
    assert can.faces["wrap"].width == round(2 * np.pi * can.size_mm["radius"] * PX_PER_MM)


def test_the_brand_is_printed_once(catalog) -> None:  # type: ignore[no-untyped-def]
    """The light brand plate appears only inside the brand region: no other face carries it."""
    p = catalog[0]
    for name, face in p.faces.items():
        pixels = np.asarray(face)
        plate = np.asarray((pixels > 240).all(axis=2))
        if name == p.brand_region.face:
            h, w = plate.shape
            r = p.brand_region
            inside = plate[int(r.v0 * h) : int(r.v1 * h), int(r.u0 * w) : int(r.u1 * w)].sum()
            assert inside > 0.5 * plate.sum()
        elif name != p.barcode_region.face:
            assert plate.sum() == 0, name


def test_deterministic(catalog) -> None:  # type: ignore[no-untyped-def]
    again = demo_catalog()
    for a, b in zip(catalog, again, strict=True):
        buf_a, buf_b = io.BytesIO(), io.BytesIO()
        a.faces[a.brand_region.face].save(buf_a, format="PNG")
        b.faces[b.brand_region.face].save(buf_b, format="PNG")
        assert buf_a.getvalue() == buf_b.getvalue()
    assert isinstance(Image.open(io.BytesIO(buf_a.getvalue())), Image.Image)
