"""Round trips and bad input of the LabelMe / COCO importers and the exporters, against a real database."""

from __future__ import annotations

import base64
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from sqlalchemy import func, select

from labeling.formats.labelme import read_labelme
from labeling.formats.mapping import LabelMapping
from labeling.formats.problems import Problems
from labeling.masks import mask_rle, polygon_rle, rle_area, rle_bbox
from labeling.metrics.coco_ap import coco_ap
from labeling.vocabulary import LabelStatus
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Dataset, Label, Scene, User, View
from server.services.datasets import dataset_by_name
from server.services.exports import ExportRequest, run_export
from server.services.imports import ImportProblems, import_dataset

W, H = 64, 48


def png(seed: int = 0, size: tuple[int, int] = (W, H)) -> bytes:
    out = io.BytesIO()
    Image.fromarray(np.random.default_rng(seed).integers(0, 255, (size[1], size[0], 3), dtype=np.uint8)).save(
        out, format="PNG"
    )
    return out.getvalue()


SHAPES: list[dict[str, Any]] = [
    {"label": "object/aurora", "points": [[10.25, 10.5], [30.125, 10.0], [30.0, 30.75], [10.0, 30.0]], "group_id": 1},
    {"label": "brandname/aurora", "points": [[12.0, 12.0], [28.0, 12.0], [28.0, 18.0], [12.0, 18.0]], "group_id": 1},
    {"label": "object/borealis", "points": [[40.0, 5.0], [60.0, 5.0], [50.0, 25.0]], "group_id": 2},
    {"label": "object/borealis", "points": [[40.0, 30.0], [60.0, 30.0], [50.0, 45.0]], "group_id": 2},
    {"label": "barcode", "points": [[2.0, 40.0], [8.0, 40.0], [8.0, 46.0]], "group_id": None},
]


def labelme_folder(root: Path, shapes: list[dict[str, Any]] | None = None, scenes: int = 2, views: int = 2) -> Path:
    for s in range(scenes):
        folder = root / f"scene{s}"
        folder.mkdir(parents=True)
        for v in range(views):
            (folder / f"v{v}.png").write_bytes(png(10 * s + v))
            doc: dict[str, Any] = {
                "version": "5.5.0",
                "flags": {},
                "shapes": [
                    {**sh, "shape_type": "polygon", "flags": {}, "description": ""} for sh in (shapes or SHAPES)
                ],
                "imagePath": f"v{v}.png",
                "imageData": None,
                "imageHeight": H,
                "imageWidth": W,
            }
            (folder / f"v{v}.json").write_text(json.dumps(doc))
    return root


def run_import(database: Database, blobs: BlobStore, user: User, fmt: str, path: Path, **kw: object):  # type: ignore[no-untyped-def]
    with database.write_session() as session:
        return import_dataset(session, blobs, fmt, path, "imported", user, **kw)  # type: ignore[arg-type]


def export(database: Database, blobs: BlobStore, fmt: str, out: Path, **kw: object) -> dict[str, object]:
    with database.read_session() as session:
        dataset = dataset_by_name(session, "imported")
        assert dataset is not None
        return run_export(session, blobs, ExportRequest(format=fmt, dataset_id=dataset.id, **kw), out)  # type: ignore[arg-type]


def count(database: Database, model: type) -> int:
    with database.read_session() as session:
        return int(session.scalar(select(func.count()).select_from(model)) or 0)


def test_labelme_round_trip_keeps_shapes(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    source = labelme_folder(tmp_path / "in")
    summary = run_import(database, blobs, admin_user, "labelme", source)
    assert summary.views == 4 and summary.labels == {"object": 8, "brandname": 4, "barcode": 4}
    export(database, blobs, "labelme", tmp_path / "out")
    for s in range(2):
        for v in range(2):
            original = json.loads((source / f"scene{s}" / f"v{v}.json").read_text())["shapes"]
            again = json.loads((tmp_path / "out" / "images" / f"scene{s}" / f"{v:04d}.json").read_text())
            assert again["imagePath"] == f"{v:04d}.png" and (again["imageWidth"], again["imageHeight"]) == (W, H)
            assert (tmp_path / "out" / "images" / f"scene{s}" / f"{v:04d}.png").read_bytes() == png(10 * s + v)
            # the points are fitted to labelme's rasteriser (labeling.formats.labelme_pixels); read back, the
            # shapes are the ones the first import read
            first = read_labelme(source / f"scene{s}" / f"v{v}.json", Problems())
            second = read_labelme(tmp_path / "out" / "images" / f"scene{s}" / f"{v:04d}.json", Problems())
            assert first is not None and second is not None and len(again["shapes"]) == len(original)
            key = lambda sh: (sh.label, sh.points[0])  # noqa: E731
            for a, b in zip(sorted(first.shapes, key=key), sorted(second.shapes, key=key), strict=True):
                assert a.label == b.label and a.group_id == b.group_id
                assert np.allclose(a.points, b.points, atol=1e-6)


def test_coco_round_trip_keeps_areas_and_boxes(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    (tmp_path / "in" / "sceneA").mkdir(parents=True)
    (tmp_path / "in" / "sceneA" / "a.png").write_bytes(png(1))
    ring = np.zeros((H, W), dtype=bool)
    ring[5:40, 5:40] = True
    ring[15:25, 15:25] = False
    rle = mask_rle(ring)
    doc = {
        "images": [{"id": 7, "file_name": "sceneA/a.png", "width": W, "height": H}],
        "categories": [{"id": 3, "name": "object/aurora"}, {"id": 9, "name": "brandname/borealis"}],
        "annotations": [
            {"id": 1, "image_id": 7, "category_id": 9, "segmentation": [[40, 2, 60, 2, 60, 12, 40, 12]], "iscrowd": 0},
            {"id": 2, "image_id": 7, "category_id": 3, "segmentation": rle, "iscrowd": 0},
        ],
    }
    (tmp_path / "in" / "ann.json").write_text(json.dumps(doc))
    run_import(database, blobs, admin_user, "coco", tmp_path / "in" / "ann.json")
    export(database, blobs, "coco", tmp_path / "out")
    out = json.loads((tmp_path / "out" / "annotations" / "all.json").read_text())
    by_kind = {a["category_id"]: a for a in out["annotations"]}
    cats = {c["id"]: c["name"] for c in out["categories"]}
    polygon = next(a for cid, a in by_kind.items() if cats[cid] == "brandname/borealis")
    ringed = next(a for cid, a in by_kind.items() if cats[cid] == "object/aurora")
    expected_poly = polygon_rle([[(40, 2), (60, 2), (60, 12), (40, 12)]], W, H)
    assert abs(polygon["area"] - rle_area(expected_poly)) <= 0.5
    assert np.allclose(polygon["bbox"], rle_bbox(expected_poly), atol=0.5)
    assert abs(ringed["area"] - rle_area(rle)) <= 0.5
    assert np.allclose(ringed["bbox"], rle_bbox(rle), atol=0.5)
    # a perfect prediction of the exported file scores AP 1.0
    results = [
        {
            "image_id": a["image_id"],
            "category_id": a["category_id"],
            "score": 1.0,
            "segmentation": polygon_rle(
                [[(p[k], p[k + 1]) for k in range(0, len(p), 2)] for p in a["segmentation"]], W, H
            ),
        }
        for a in out["annotations"]
    ]
    assert coco_ap(out, results)["AP"] == pytest.approx(1.0)


def test_dry_run_and_mapping_skip(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    shapes = [{**SHAPES[0], "label": "can"}, {**SHAPES[2], "label": "noise"}]
    source = labelme_folder(tmp_path / "in", shapes, scenes=1, views=2)
    (tmp_path / "map.json").write_text(json.dumps({"can": {"kind": "object", "product": "aurora"}, "noise": None}))
    mapping = LabelMapping.load(tmp_path / "map.json")
    dry = run_import(database, blobs, admin_user, "labelme", source, mapping=mapping, dry_run=True)
    assert dry.views == 2 and dry.labels == {"object": 2} and dry.skipped_labels == {"noise": 2}
    assert "would import 2 view(s)" in dry.lines()[0]
    assert count(database, View) == 0
    run_import(database, blobs, admin_user, "labelme", source, mapping=mapping)
    assert count(database, Label) == 2
    again = run_import(database, blobs, admin_user, "labelme", source, mapping=mapping)
    assert again.views == 0 and again.skipped_views == 2 and count(database, Label) == 2


def _bad(root: Path, name: str, doc: object) -> None:
    (root / "scene0" / name).write_text(doc if isinstance(doc, str) else json.dumps(doc))


@pytest.mark.parametrize(
    ("break_it", "where", "needle"),
    [
        (lambda r: _bad(r, "v1.json", "{not json"), "v1.json", "not readable JSON"),
        (
            lambda r: _bad(
                r,
                "v1.json",
                {
                    "imageHeight": H,
                    "imageWidth": W,
                    "imagePath": "v1.png",
                    "shapes": [{"label": "object", "points": [[1, 1], [5, 5]], "shape_type": "circle"}],
                },
            ),
            "v1.json: shapes[0].shape_type",
            "not supported",
        ),
        (
            lambda r: _bad(
                r,
                "v1.json",
                {
                    "imageHeight": H,
                    "imageWidth": W,
                    "imagePath": "v1.png",
                    "shapes": [{"label": "object", "points": [[1, "a"], [5, 5], [3, 9]]}],
                },
            ),
            "v1.json: shapes[0].points",
            "number pairs",
        ),
        (
            lambda r: _bad(r, "v1.json", {"imageHeight": 99, "imageWidth": W, "imagePath": "v1.png", "shapes": []}),
            "v1.json: imageWidth/imageHeight",
            "64 × 48",
        ),
        (
            lambda r: _bad(
                r,
                "v1.json",
                {
                    "imageHeight": H,
                    "imageWidth": W,
                    "imagePath": "v1.png",
                    "shapes": [{"label": "mystery", "points": [[1, 1], [9, 1], [5, 9]]}],
                },
            ),
            "v1.json: shapes[0].label",
            "unknown label 'mystery'",
        ),
        (
            lambda r: _bad(
                r,
                "v1.json",
                {
                    "imageHeight": H,
                    "imageWidth": W,
                    "imagePath": "v1.png",
                    "shapes": [{"label": "object/nope", "points": [[1, 1], [9, 1], [5, 9]]}],
                },
            ),
            "v1.json: shapes[0].label",
            "unknown product 'nope'",
        ),
        (
            lambda r: _bad(
                r,
                "v1.json",
                {
                    "imageHeight": H,
                    "imageWidth": W,
                    "imagePath": "v1.png",
                    "shapes": [{"label": "object", "points": [[1, 1], [90, 1], [5, 9]]}],
                },
            ),
            "v1.json: shapes[0].points",
            "outside",
        ),
    ],
)
def test_bad_labelme_input_imports_nothing(
    database: Database,
    blobs: BlobStore,
    admin_user: User,
    products: list[str],
    tmp_path: Path,
    break_it: Any,
    where: str,
    needle: str,
) -> None:
    source = labelme_folder(tmp_path / "in", scenes=1, views=2)
    break_it(source)
    with pytest.raises(ImportProblems) as info:
        run_import(database, blobs, admin_user, "labelme", source)
    problem = info.value.problems.items[0]
    assert problem.where.endswith(where), problem
    assert needle in problem.message, problem
    assert count(database, View) == 0 and count(database, Label) == 0
    with database.read_session() as session:
        assert dataset_by_name(session, "imported") is None


def test_zip_path_escaping_the_target_is_refused(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    bundle = tmp_path / "evil.zip"
    with zipfile.ZipFile(bundle, "w") as archive:
        archive.writestr("../../outside.json", "{}")
        archive.writestr("ok/v.json", "{}")
    with pytest.raises(ImportProblems) as info:
        run_import(database, blobs, admin_user, "labelme", bundle)
    assert "escapes the target folder" in info.value.message
    assert not (tmp_path.parent / "outside.json").exists()
    assert count(database, View) == 0


def test_labelme_zip_with_image_data(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    bundle = tmp_path / "set.zip"
    doc = {
        "imageHeight": H,
        "imageWidth": W,
        "imagePath": None,
        "imageData": base64.b64encode(png(5)).decode(),
        "shapes": SHAPES[:1],
    }
    with zipfile.ZipFile(bundle, "w") as archive:
        archive.writestr("a.json", json.dumps(doc))
    summary = run_import(database, blobs, admin_user, "labelme", bundle)
    assert summary.views == 1 and summary.labels == {"object": 1}


def test_export_filters_status_and_brandname_criterion(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    tilted: list[dict[str, Any]] = [
        {"label": "brandname/aurora", "points": [[10, 10], [20, 30], [15, 32], [5, 12]], "group_id": 3}
    ]
    source = labelme_folder(tmp_path / "in", [*SHAPES, *tilted], scenes=3, views=1)
    run_import(database, blobs, admin_user, "labelme", source, status=LabelStatus.draft)
    assert export(database, blobs, "coco", tmp_path / "accepted")["labels"] == 0
    drafts = export(database, blobs, "coco", tmp_path / "drafts", statuses=(LabelStatus.draft,))
    assert drafts["labels"] == 3 * 4  # the steep brand name fails the ±45° criterion
    everything = export(
        database, blobs, "coco", tmp_path / "all", statuses=(LabelStatus.draft,), include_failing_brandnames=True
    )
    assert everything["labels"] == 3 * 5
    split = export(
        database, blobs, "yolo", tmp_path / "split", statuses=(LabelStatus.draft,), split="train=0.67,val=0.33", seed=1
    )
    scenes = split["split_scenes"]
    assert isinstance(scenes, dict) and not set(scenes["train"]) & set(scenes["val"])
    assert split["splits"] == {"train": 2, "val": 1}
    assert (tmp_path / "split" / "data.yaml").read_text().startswith('train: "images/train"')  # no cwd-bound path


@pytest.mark.parametrize("fmt", ["labelme", "coco"])
def test_reading_directions_and_visible_fractions_survive_export_and_import(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path, fmt: str
) -> None:
    """Upside down (180°), exactly on the rule's edge (45° passes, -45.000001° fails) and a guess: after an
    export read back by our importer, every brand name reads the same way and the criterion says the same."""
    brand = [[12.0, 12.0], [28.0, 12.0], [28.0, 18.0], [12.0, 18.0]]
    readings: list[float | None] = [180.0, 45.0, -45.000001, None]
    shapes: list[dict[str, Any]] = [
        {"label": "brandname/aurora", "points": [[x + 8 * i, y + 6 * i] for x, y in brand], "group_id": i + 1}
        | ({"textpnp:reading_deg": r} if r is not None else {})
        | {"textpnp:visible_fraction": 0.75}
        for i, r in enumerate(readings)
    ]
    run_import(database, blobs, admin_user, "labelme", labelme_folder(tmp_path / "in", shapes, scenes=1, views=1))

    def stored(dataset: str) -> list[tuple[float | None, bool, bool, float | None]]:
        with database.read_session() as session:
            rows = session.execute(
                select(Label.reading_deg, Label.reading_guessed, Label.meets_criterion, Label.visible_fraction)
                .join(View, View.id == Label.view_id)
                .join(Scene, Scene.id == View.scene_id)
                .join(Dataset, Dataset.id == Scene.dataset_id)
                .where(Dataset.name == dataset)
                .order_by(Label.instance)
            ).all()
        return [tuple(r) for r in rows]  # type: ignore[misc]

    first = stored("imported")
    assert [(r, g, m) for r, g, m, _ in first] == [
        (180.0, False, False),
        (45.0, False, True),
        (-45.000001, False, False),
        (0.0, True, True),
    ]
    assert {v for *_, v in first} == {0.75}
    export(database, blobs, fmt, tmp_path / "out", include_failing_brandnames=True)
    with database.write_session() as session:
        target = tmp_path / "out" / ("annotations/all.json" if fmt == "coco" else "images")
        import_dataset(session, blobs, fmt, target, "again", admin_user)  # COCO: images found without --images
    assert stored("again") == first
