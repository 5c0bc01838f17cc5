"""Each export of a rendered dataset read by its format's own tool (pycocotools, labelme, datumaro, ultralytics),
from a working directory outside the export."""

from __future__ import annotations

import collections
import json
import os
import subprocess
import sys
import uuid
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pycocotools.mask as mask_utils
import pytest
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from labeling.formats.model import categories_for
from server.blobs import BlobStore
from server.db.engine import Database
from server.services.exports import ExportRequest, catalog_entries, run_export

SPLIT = "train=0.5,val=0.25,test=0.25"


def export(database: Database, blobs: BlobStore, dataset_id: int, fmt: str, out: Path, **kw: Any) -> dict[str, Any]:
    # the rendered labels are drafts: export every status, and every brand name whatever its angle
    request = ExportRequest(fmt, dataset_id, statuses=(), include_failing_brandnames=True, **kw)
    with database.read_session() as session:
        return run_export(session, blobs, request, out)


@pytest.fixture(scope="session")
def ultralytics_config(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """ultralytics' settings folder (it picks it once, at its first import): a temporary one, holding the font
    ``check_det_dataset`` looks for, so that nothing is written to the home folder and nothing downloaded."""
    config = tmp_path_factory.mktemp("ultralytics-config")
    (config / "Ultralytics").mkdir()
    (config / "Ultralytics" / "Arial.ttf").write_bytes(b"")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("YOLO_CONFIG_DIR", str(config))
        patch.setenv("YOLO_OFFLINE", "1")
        yield config / "Ultralytics"


@pytest.fixture
def elsewhere(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Run the readers from a working directory that is not the export's."""
    folder = tmp_path / "elsewhere"
    folder.mkdir()
    monkeypatch.chdir(folder)
    return folder


def test_coco_areas_are_pycocotools_own_and_a_perfect_detection_scores_ap_1(
    database: Database, blobs: BlobStore, single_dataset: int, tmp_path: Path, elsewhere: Path
) -> None:
    manifest = export(database, blobs, single_dataset, "coco", tmp_path / "coco", split=SPLIT)
    with database.read_session() as session:
        catalog = {c.id: c.name for c in categories_for(catalog_entries(session))}
    held: set[str] = set()
    total = 0
    for split, views in manifest["splits"].items():
        coco = COCO(str(tmp_path / "coco" / "annotations" / f"{split}.json"))
        assert len(coco.imgs) == views
        assert sorted(coco.anns) == list(range(1, len(coco.anns) + 1))  # ids from 1 within the file
        for ann in coco.anns.values():
            rle = coco.annToRLE(ann)
            assert ann["area"] == float(mask_utils.area(rle))  # rasterised from the vertices as written
            assert ann["bbox"] == mask_utils.toBbox(rle).tolist()
        for image in coco.imgs.values():  # file_name is relative to images/, beside annotations/
            assert (tmp_path / "coco" / "images" / image["file_name"]).is_file()
        names = {c["id"]: c["name"] for c in coco.dataset["categories"]}
        assert all(catalog[cid] == name for cid, name in names.items())  # the catalog's ids
        held |= set(names.values())
        used = {names[a["category_id"]] for a in coco.anns.values()}
        total += len(coco.anns)
        results = [
            {"image_id": a["image_id"], "category_id": a["category_id"], "segmentation": coco.annToRLE(a), "score": 1.0}
            for a in coco.anns.values()
        ]
        evaluation = COCOeval(coco, coco.loadRes(results), "segm")
        evaluation.evaluate()
        evaluation.accumulate()
        evaluation.summarize()
        assert evaluation.stats[0] == pytest.approx(1.0)
    # only the categories the export holds are listed: no placeholder (the bare kinds have no labels here)
    assert total == manifest["labels"] > 0 and used <= held and "object" not in held


def test_datumaro_reads_the_coco_and_cvat_exports_from_elsewhere(
    database: Database, blobs: BlobStore, single_dataset: int, tmp_path: Path, elsewhere: Path
) -> None:
    from datumaro.components.annotation import AnnotationType
    from datumaro.components.dataset import Dataset

    coco_manifest = export(database, blobs, single_dataset, "coco", tmp_path / "coco", split=SPLIT)
    cvat_manifest = export(database, blobs, single_dataset, "cvat", tmp_path / "cvat", split=SPLIT)
    for split, views in coco_manifest["splits"].items():
        file = tmp_path / "coco" / "annotations" / f"{split}.json"
        doc = json.loads(file.read_text())
        dataset = Dataset.import_from(str(file), "coco_instances")
        assert len(dataset) == views
        polygons = [a for item in dataset for a in item.annotations if a.type == AnnotationType.polygon]
        assert len(polygons) == sum(len(a["segmentation"]) for a in doc["annotations"])
        for item in dataset:
            assert item.media.has_data and item.media.data.shape[:2] == (item.media.size[0], item.media.size[1])
    dataset = Dataset.import_from(str(tmp_path / "cvat"), "cvat")
    assert {s: len(dataset.get_subset(s)) for s in dataset.subsets()} == cvat_manifest["splits"]
    labels = dataset.categories()[AnnotationType.label]
    for item in dataset:
        assert item.media.has_data and item.media.data.shape[0] == item.media.size[0]
        for polygon in (a for a in item.annotations if a.type == AnnotationType.polygon):
            name = labels[polygon.label].name
            assert "instance" in polygon.attributes and polygon.attributes["instance"] >= 1
            if name.startswith("brandname/"):  # the reading direction survives CVAT's own reader
                assert -180.0 <= float(polygon.attributes["textpnp:reading_deg"]) <= 180.0
    sources = {p.get("source") for x in (tmp_path / "cvat").glob("*.xml") for p in ET.parse(x).iter("polygon")}
    assert sources and sources <= {"manual", "auto", "semi-auto", "file"}


def _labelme_instances(folder: Path) -> dict[tuple[str, str, int], np.ndarray[Any, Any]]:
    """labelme's own reading (``LabelFile``, ``shape_to_mask``) of every file: instance → mask, grouped the way
    labelme's ``labelme2coco.py`` groups shapes (label, group_id)."""
    import labelme
    from labelme.utils import shape_to_mask

    out: dict[tuple[str, str, int], np.ndarray[Any, Any]] = {}
    files = sorted(folder.rglob("*.json"))
    assert files
    for file in files:
        label_file = labelme.LabelFile(filename=str(file))
        image = labelme.utils.img_data_to_arr(label_file.image_data)
        for shape in label_file.shapes:
            mask = shape_to_mask(image.shape[:2], shape["points"], shape["shape_type"])
            group = shape["group_id"] if shape["group_id"] is not None else uuid.uuid1().int
            key = (file.relative_to(folder).with_suffix("").as_posix(), shape["label"], group)
            out[key] = out[key] | mask if key in out else mask
    return out


def test_labelme_rasterises_our_polygons_to_our_pixels(
    database: Database, blobs: BlobStore, single_dataset: int, tmp_path: Path, elsewhere: Path
) -> None:
    export(database, blobs, single_dataset, "labelme", tmp_path / "labelme")
    export(database, blobs, single_dataset, "coco", tmp_path / "coco")
    labelme_masks = _labelme_instances(tmp_path / "labelme" / "images")
    coco = COCO(str(tmp_path / "coco" / "annotations" / "all.json"))
    names = {c["id"]: c["name"] for c in coco.dataset["categories"]}
    ious: list[tuple[int, float, float]] = []
    for ann in coco.anns.values():
        stem = coco.imgs[ann["image_id"]]["file_name"].rsplit(".", 1)[0]
        theirs = labelme_masks.pop((stem, names[ann["category_id"]], ann["attributes"]["instance"]))
        ours = coco.annToMask(ann).astype(bool)
        iou = (ours & theirs).sum() / (ours | theirs).sum()
        # labelme2coco.py's area: pycocotools' area of labelme's mask
        area = float(mask_utils.area(mask_utils.encode(np.asfortranarray(theirs.astype(np.uint8)))))
        ious.append((int(ours.sum()), float(iou), area / ann["area"] - 1))
    assert not labelme_masks  # every labelme instance is one of our labels
    large = [(iou, da) for n, iou, da in ious if n >= 1000]
    assert large and min(iou for iou, _ in large) >= 0.98
    assert max(abs(da) for _, da in large) <= 0.01
    total_ours = sum(n for n, _, _ in ious)
    total_theirs = sum(n * (1 + da) for n, _, da in ious)
    assert abs(total_theirs / total_ours - 1) <= 0.01
    # without the half-pixel shift, labelme's masks would be a pixel wider and taller: the small labels show it
    small = [iou for n, iou, _ in ious if n < 1000]
    assert not small or np.median(small) >= 0.9


def test_ultralytics_verifies_the_yolo_export_from_anywhere(
    database: Database,
    blobs: BlobStore,
    single_dataset: int,
    tmp_path: Path,
    elsewhere: Path,
    ultralytics_config: Path,
) -> None:
    manifest = export(database, blobs, single_dataset, "yolo", tmp_path / "yolo", split=SPLIT)
    reader = Path(__file__).with_name("yolo_reader.py")
    done = subprocess.run(
        [sys.executable, str(reader), str(tmp_path / "yolo" / "data.yaml")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=elsewhere,
        env={**os.environ, "YOLO_CONFIG_DIR": str(ultralytics_config.parent), "YOLO_OFFLINE": "1"},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    data = json.loads(done.stdout.strip().splitlines()[-1])
    assert Path(data["config_dir"]) == ultralytics_config
    names = {int(k): v for k, v in data["names"].items()}
    assert set(data["keys"]) >= {"train", "val", "test"}
    with database.read_session() as session:
        catalog = {c.id: c.name for c in categories_for(catalog_entries(session))}
    assert list(names.values()) == [catalog[i] for i in manifest["exported_categories"]]
    counts: collections.Counter[str] = collections.Counter()
    used: set[int] = set()
    for split in ("train", "val", "test"):
        rows = data["splits"][split]
        assert len(rows) == manifest["splits"][split]
        for row in rows:
            counts.update({k: row[k] for k in ("missing", "found", "empty", "corrupt")})
            assert not row["msg"], row["msg"]
            used |= {int(line.split()[0]) for line in Path(row["label"]).read_text().splitlines()}
    assert counts["missing"] == counts["corrupt"] == 0 and counts["found"] == manifest["views"]
    assert used == set(range(len(names)))  # every class has labels: no placeholder class
