"""``textpnp synth products`` against a real database."""

from __future__ import annotations

from pathlib import Path

import pytest
from PIL import Image
from sqlalchemy import func, select

from server.db.engine import Database
from server.db.models import Product
from tests.conftest import Run


def _photo(path: Path, colour: tuple[int, int, int] = (200, 30, 30)) -> Path:
    Image.new("RGB", (120, 80), colour).save(path)
    return path


def test_demo_catalog_installs_once_with_textures(textpnp: Run, database: Database) -> None:
    assert "20 demo product(s)" in textpnp("synth", "products", "demo").stdout
    assert "20 demo product(s)" in textpnp("synth", "products", "demo").stdout
    with database.read_session() as session:
        assert session.scalar(select(func.count()).select_from(Product)) == 20
        box = session.scalar(select(Product).where(Product.slug == "demo-aurora"))
        can = session.scalar(select(Product).where(Product.slug == "demo-orbit"))
        assert box is not None and can is not None
        assert set(box.textures) == {"front", "back", "left", "right", "top", "bottom"}
        assert set(can.textures) == {"wrap", "top", "bottom"}
        assert box.brand_region and box.brand_region["face"] == "front" and box.barcode and box.T_brand_grasp
    listing = textpnp("synth", "products", "list").stdout
    assert "demo-titan" in listing and "20 product(s)" in listing


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_add_product_from_photos_and_bad_input(textpnp: Run, database: Database, tmp_path: Path) -> None:
    wrap = _photo(tmp_path / "wrap.png")
    done = textpnp(
        "synth",
        "products",
        "add",
        "my-can",
        "--brand",
        "MYCAN",
        "--shape",
        "cylinder",
        "--size",
        "33x115",
        "--face",
        f"wrap={wrap}",
        "--brand-region",
        "wrap:0.1,0.3,0.4,0.5",
        "--barcode",
        "4006381333931",
    )
    assert "added my-can" in done.stdout and "wrap" in done.stdout
    missing = textpnp(
        "synth",
        "products",
        "add",
        "box1",
        "--brand",
        "B",
        "--shape",
        "box",
        "--size",
        "10x10x10",
        "--face",
        f"front={wrap}",
        check=False,
    )
    assert missing.returncode == 1 and "needs photos of back, bottom, left, right, top" in missing.stderr
    (tmp_path / "bad.png").write_bytes(b"not an image")
    bad = textpnp(
        "synth",
        "products",
        "add",
        "can2",
        "--brand",
        "C",
        "--shape",
        "cylinder",
        "--size",
        "30x100",
        "--face",
        f"wrap={tmp_path / 'bad.png'}",
        check=False,
    )
    assert bad.returncode == 1 and "faces.wrap" in bad.stderr and "not a decodable image" in bad.stderr
    size = textpnp(
        "synth",
        "products",
        "add",
        "can3",
        "--brand",
        "C",
        "--shape",
        "cylinder",
        "--size",
        "30x100x5",
        "--face",
        f"wrap={wrap}",
        check=False,
    )
    assert size.returncode == 1 and "size:" in size.stderr
    region = textpnp(
        "synth",
        "products",
        "add",
        "can4",
        "--brand",
        "C",
        "--shape",
        "cylinder",
        "--size",
        "30x100",
        "--face",
        f"wrap={wrap}",
        "--brand-region",
        "front:0,0,1,1",
        check=False,
    )
    assert region.returncode == 1 and "brand_region.face" in region.stderr
    with database.read_session() as session:
        assert session.scalar(select(func.count()).select_from(Product)) == 1
