"""Evaluation against a benchmark in a real database: which brand names count, Δθ, prediction maps, COCO AP, and
results made against an export's category ids."""

from __future__ import annotations

import io
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from sqlalchemy import select

from labeling.formats.model import prediction_map_path
from labeling.geometry import RotatedRect
from labeling.masks import polygon_mask
from labeling.vocabulary import Environment, LabelKind, LabelStatus, ProductShape, Subset
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import DatasetKind
from server.db.models import Product, User
from server.schemas.datasets import DatasetCreate
from server.schemas.labels import LabelCreate
from server.schemas.products import ProductCreate
from server.schemas.scenes import SceneCreate
from server.schemas.views import Intrinsics, ViewMeta
from server.services.datasets import create_dataset
from server.services.errors import InvalidInput
from server.services.evaluation import current_categories, evaluate_coco, evaluate_segmentation
from server.services.exports import ExportRequest, run_export
from server.services.labels import add_label
from server.services.products import create_product
from server.services.scenes import create_scene
from server.services.views import create_view

W, H = 200, 150


def quad(cx: float, cy: float, w: float, h: float, angle_deg: float) -> list[list[float]]:
    """A w × h rectangle centred at (cx, cy) px whose long side is at ``angle_deg`` (counter-clockwise on screen)."""
    return [[round(x, 3), round(y, 3)] for x, y in RotatedRect(cx, cy, w, h, angle_deg, False).corners()]


@dataclass(frozen=True)
class Truth:
    kind: LabelKind
    product: str
    polygon: list[list[float]]
    visible: float | None = None


@dataclass(frozen=True)
class Bench:
    dataset_id: int
    views: list[tuple[str, int, int]]  # (scene, index, view id)


def bench(database: Database, blobs: BlobStore, user: User, views: dict[tuple[str, int], list[Truth]]) -> Bench:
    """A benchmark dataset: one single-1 scene per scene name, its views, accepted labels."""
    buffer = io.BytesIO()
    Image.new("RGB", (W, H), (120, 110, 100)).save(buffer, format="PNG")
    made = []
    with database.write_session() as session:
        ids = dict(session.execute(select(Product.slug, Product.id)).all())
        dataset = create_dataset(session, DatasetCreate(name="bench", kind=DatasetKind.benchmark))
        scenes: dict[str, int] = {}
        for (scene_name, index), labels in views.items():
            if scene_name not in scenes:
                scene = create_scene(
                    session,
                    SceneCreate(
                        dataset_id=dataset.id, name=scene_name, environment=Environment.real, subset=Subset.single_1
                    ),
                )
                scenes[scene_name] = scene.id
            meta = ViewMeta(
                scene_id=scenes[scene_name], index=index, intrinsics=Intrinsics(fx=100, fy=100, cx=100, cy=75)
            )
            view = create_view(session, blobs, meta, buffer.getvalue())
            for t in labels:
                fields = LabelCreate(
                    view_id=view.id,
                    kind=t.kind,
                    product_id=ids[t.product],
                    instance=1,
                    polygon=[t.polygon],
                    status=LabelStatus.accepted,
                    visible_fraction=t.visible,
                )
                add_label(session, view, fields, user)
            made.append((scene_name, index, view.id))
        session.commit()
        return Bench(dataset.id, made)


def brand(product: str, polygon: list[list[float]], visible: float | None = None) -> Truth:
    return Truth(LabelKind.brandname, product, polygon, visible)


def results_file(
    path: Path, database: Database, entries: list[tuple[int, str, Any]], ids: dict[str, int] | None = None
) -> Path:
    """A COCO results file: (view id, category name, segmentation) with the current catalog's ids."""
    if ids is None:
        with database.read_session() as session:
            ids = {c.name: c.id for c in current_categories(session).categories}
    path.write_text(
        json.dumps(
            [{"image_id": v, "category_id": ids[name], "segmentation": seg, "score": 1.0} for v, name, seg in entries]
        )
    )
    return path


def write_maps(root: Path, database: Database, b: Bench, truth: dict[tuple[str, int], list[Truth]]) -> Path:
    """The ground truth's own class maps (pixel = the product's 1-based catalog position) at the shared path."""
    with database.read_session() as session:
        position = {slug: i + 1 for i, slug in enumerate(session.scalars(select(Product.slug).order_by(Product.id)))}
    for scene, index, _ in b.views:
        classes = np.zeros((H, W), np.uint8)
        for t in truth[(scene, index)]:
            if t.kind is LabelKind.brandname:
                classes[polygon_mask([[(x, y) for x, y in t.polygon]], W, H)] = position[t.product]
        target = root / prediction_map_path(scene, index)
        target.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(classes).save(target)
    return root


# the numbering before ids were fixed per product: kind × product in catalog order
OLD_SCHEME = ["object", "object/aurora", "object/borealis", "brandname", "brandname/aurora", "brandname/borealis"]


def flat(polygon: list[list[float]]) -> list[list[float]]:
    return [[c for p in polygon for c in p]]


def test_table2_counts_every_visible_brand_name_at_any_angle(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    """A brand name at 60° fails the ±45° training criterion but is on the benchmark; one 30% visible is not."""
    steep = quad(70, 60, 80, 20, 60.0)
    truth = {
        ("s1", 0): [brand("aurora", steep), brand("borealis", quad(150, 110, 60, 16, 0.0), visible=0.3)],
        ("s1", 1): [brand("borealis", quad(100, 75, 70, 18, 10.0), visible=0.8)],
    }
    b = bench(database, blobs, admin_user, truth)
    pred = results_file(
        tmp_path / "pred.json",
        database,
        [
            (b.views[0][2], "brandname/aurora", flat(steep)),
            (b.views[1][2], "brandname/borealis", flat(truth[("s1", 1)][0].polygon)),
        ],
    )
    with database.read_session() as session:
        row = evaluate_segmentation(session, b.dataset_id, pred).rows[0]
    assert (row.visible, row.f_score, row.low_iou) == (2, 1.0, 0)
    assert row.mean_iou == pytest.approx(1.0) and row.mean_dtheta_deg == pytest.approx(0.0, abs=1e-9)
    # exports keep the training criterion: the steep brand name is not written by default
    with database.read_session() as session:
        manifest = run_export(session, blobs, ExportRequest("coco", b.dataset_id), tmp_path / "x")
    assert manifest["labels"] == 1


@pytest.mark.parametrize(("size", "angle"), [((30.0, 8.0), 17.0), ((90.0, 24.0), -33.0), ((44.0, 12.0), 71.0)])
def test_an_exact_prediction_has_delta_theta_zero(
    database: Database,
    blobs: BlobStore,
    admin_user: User,
    products: list[str],
    tmp_path: Path,
    size: tuple[float, float],
    angle: float,
) -> None:
    """Ground truth and prediction rectangles are fitted the same way: a map equal to the truth gives Δθ 0."""
    truth = {("s1", 3): [brand("aurora", quad(90, 70, *size, angle))]}
    b = bench(database, blobs, admin_user, truth)
    maps = write_maps(tmp_path / "maps", database, b, truth)
    with database.read_session() as session:
        result = evaluate_segmentation(session, b.dataset_id, maps)
    row = result.rows[0]
    assert result.missing == [] and row.visible == 1 and row.low_iou == 0
    assert row.mean_iou == pytest.approx(1.0)
    assert row.mean_dtheta_deg == pytest.approx(0.0, abs=1e-9)


def test_a_view_without_its_prediction_map_is_reported_and_missed(
    database: Database,
    blobs: BlobStore,
    admin_user: User,
    products: list[str],
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
) -> None:
    truth = {("s1", v): [brand("aurora", quad(90, 70, 60, 16, 5.0))] for v in range(3)}
    b = bench(database, blobs, admin_user, truth)
    maps = write_maps(tmp_path / "maps", database, b, truth)
    (maps / prediction_map_path("s1", 2)).unlink()
    (maps / "s1" / "2.png").write_bytes((maps / prediction_map_path("s1", 1)).read_bytes())  # the old, wrong name
    with caplog.at_level(logging.WARNING), database.read_session() as session:
        result = evaluate_segmentation(session, b.dataset_id, maps)
    assert result.missing == ["s1/0002.png"] and result.views == 3
    row = result.rows[0]
    assert (row.visible, row.low_iou) == (3, 1)  # the view without a map is a miss, not skipped
    assert row.f_score == pytest.approx(2 / 3)
    assert "1 view(s) without a prediction map" in caplog.text and "s1/0002.png" in caplog.text


def test_coco_ap_takes_polygons_rle_and_maps_and_reports_each_kind(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    box = quad(100, 75, 120, 80, 0.0)
    name = quad(100, 75, 80, 20, 12.0)
    truth = {("s1", 0): [Truth(LabelKind.object, "aurora", box), brand("aurora", name)]}
    b = bench(database, blobs, admin_user, truth)
    view_id = b.views[0][2]
    polygons = results_file(tmp_path / "poly.json", database, [(view_id, "brandname/aurora", flat(name))])
    mask = polygon_mask([[(x, y) for x, y in name]], W, H)
    column_major = mask.T.reshape(-1).astype(np.int8)
    runs = np.diff(np.r_[0, np.flatnonzero(np.diff(column_major)) + 1, column_major.size]).tolist()
    uncompressed = results_file(
        tmp_path / "rle.json", database, [(view_id, "brandname/aurora", {"size": [H, W], "counts": runs})]
    )
    maps = write_maps(tmp_path / "maps", database, b, truth)
    for pred in (polygons, uncompressed, maps):
        with database.read_session() as session:
            ap = evaluate_coco(session, b.dataset_id, pred)
        assert set(ap) == {"segm", "bbox"}
        assert set(ap["segm"]) == {"object", "brandname"}  # no barcode ground truth: no barcode row
        assert ap["segm"]["brandname"]["AP"] == pytest.approx(1.0), pred
        assert ap["bbox"]["brandname"]["AP"] == pytest.approx(1.0), pred
        assert ap["segm"]["object"]["AP"] == pytest.approx(0.0)


def test_results_keep_their_meaning_when_the_catalog_grows_or_with_an_older_export(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    name = quad(100, 75, 80, 20, 3.0)
    b = bench(database, blobs, admin_user, {("s1", 0): [brand("borealis", name)]})
    with database.read_session() as session:
        manifest = run_export(session, blobs, ExportRequest("coco", b.dataset_id), tmp_path / "export")
    exported = {c["name"]: c["id"] for c in manifest["categories"]}  # type: ignore[attr-defined]
    pred = results_file(tmp_path / "pred.json", database, [(b.views[0][2], "brandname/borealis", flat(name))], exported)
    with database.write_session() as session:  # a product added after the export
        create_product(
            session,
            ProductCreate(
                slug="cometa", shape=ProductShape.box, brand_text="C", size_mm={"width": 1, "depth": 1, "height": 1}
            ),
        )
    with database.read_session() as session:
        assert evaluate_segmentation(session, b.dataset_id, pred).rows[0].f_score == 1.0
        assert evaluate_segmentation(session, b.dataset_id, pred, tmp_path / "export").rows[0].f_score == 1.0
    # an export numbered by another scheme: read with its manifest, the ids mean what they meant there
    old = {"categories": [{"id": i + 1, "name": n} for i, n in enumerate(OLD_SCHEME)]}
    (tmp_path / "old.json").write_text(json.dumps(old))
    old_pred = results_file(
        tmp_path / "old-pred.json",
        database,
        [(b.views[0][2], "brandname/borealis", flat(name))],
        {"brandname/borealis": 6},
    )
    with database.read_session() as session:
        with pytest.raises(InvalidInput) as info:
            evaluate_segmentation(session, b.dataset_id, old_pred)
        assert info.value.field == "pred[0].category_id"
        row = evaluate_segmentation(session, b.dataset_id, old_pred, tmp_path / "old.json").rows[0]
        ap = evaluate_coco(session, b.dataset_id, old_pred, tmp_path / "old.json")
    assert row.f_score == 1.0 and row.mean_iou == pytest.approx(1.0)
    assert ap["segm"]["brandname"]["AP"] == pytest.approx(1.0)
    (tmp_path / "bad.json").write_text(json.dumps({"categories": [{"id": 0, "name": "object"}]}))
    with database.read_session() as session, pytest.raises(InvalidInput) as bad:
        evaluate_segmentation(session, b.dataset_id, old_pred, tmp_path / "bad.json")
    assert bad.value.field == "categories[0].id"
