from __future__ import annotations

import json
import warnings
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from pycocotools.coco import COCO

from labeling.formats.bop import ProductModel, bop_view, scene_files
from labeling.formats.coco import coco_document
from labeling.formats.export import write_export
from labeling.formats.labelme import labelme_document
from labeling.formats.labelme_pixels import pillow_mask
from labeling.formats.model import ExportLabel, ExportObject, ExportView, categories_for
from labeling.formats.others import cvat_xml, semantic_maps, yolo_lines
from labeling.formats.sinks import FolderSink, ZipSink
from labeling.masks import polygon_rle
from labeling.metrics.coco_ap import coco_ap

PRODUCTS = ["aurora", "borealis"]
CATALOG = [(1, "aurora"), (2, "borealis")]  # (product id, slug) in catalog order
SQUARE = [(10.0, 10.0), (30.0, 10.0), (30.0, 30.0), (10.0, 30.0)]
TRI = [(40.0, 5.0), (60.0, 5.0), (50.0, 25.0)]


def view(view_id: int = 1, scene_id: int = 1, labels: tuple[ExportLabel, ...] | None = None) -> ExportView:
    labels = labels or (
        ExportLabel(1, "object", "aurora", 1, [SQUARE]),
        ExportLabel(2, "brandname", "borealis", 2, [TRI, [(5.0, 40.0), (15.0, 40.0), (15.0, 45.0)]]),
    )
    return ExportView(view_id, scene_id, f"s{scene_id}", view_id, 64, 48, 60.0, 60.0, 32.0, 24.0, labels=labels)


def test_category_ids_are_stable_and_start_at_one() -> None:
    cats = categories_for(CATALOG)
    assert [c.id for c in cats] == [1, 10001, 10002, 2, 20001, 20002, 3, 30001, 30002]
    assert [c.name for c in cats[:3]] == ["object", "object/aurora", "object/borealis"]
    ids = {c.name: c.id for c in cats}
    # a product added (or one deleted) leaves every other category's id as it was, whatever the kind
    grown = {c.name: c.id for c in categories_for([(1, "aurora"), (2, "borealis"), (3, "cometa")])}
    assert {n: grown[n] for n in ids} == ids and grown["brandname/cometa"] == 20003
    shrunk = {c.name: c.id for c in categories_for([(2, "borealis")])}
    assert shrunk["barcode/borealis"] == ids["barcode/borealis"]
    with pytest.raises(ValueError, match="product_id"):
        categories_for([(10_000, "too-far")])


def test_coco_loads_in_pycocotools_without_warnings_and_scores_perfect_prediction_ap_1() -> None:
    doc = coco_document([view(1), view(2, 2)], categories_for(CATALOG))
    assert [a["id"] for a in doc["annotations"]] == [1, 2, 3, 4]  # from 1 within the document
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        coco = COCO()
        coco.dataset = doc
        coco.createIndex()
    ann = coco.anns[1]
    assert ann["area"] == 400 and ann["bbox"] == [10.0, 10.0, 20.0, 20.0] and ann["iscrowd"] == 0
    results = [
        {
            "image_id": a["image_id"],
            "category_id": a["category_id"],
            "segmentation": polygon_rle([SQUARE], 64, 48),
            "score": 1.0,
        }
        for a in doc["annotations"][:1]
    ]
    perfect = [
        {
            "image_id": a["image_id"],
            "category_id": a["category_id"],
            "segmentation": polygon_rle(
                [[(p[k], p[k + 1]) for k in range(0, len(p), 2)] for p in a["segmentation"]], 64, 48
            ),
            "score": 1.0,
        }
        for a in doc["annotations"]
    ]
    assert coco_ap(doc, perfect)["AP"] == pytest.approx(1.0)
    assert coco_ap(doc, results)["AP"] < 1.0
    with pytest.raises(ValueError, match="start at 1"):
        coco_ap({**doc, "annotations": [{**doc["annotations"][0], "id": 0}]}, perfect)


def test_labelme_document_is_exactly_labelme_shaped() -> None:
    doc = labelme_document(view(), "0001.png")
    assert set(doc) == {"version", "flags", "shapes", "imagePath", "imageData", "imageHeight", "imageWidth"}
    assert doc["imageData"] is None and (doc["imageWidth"], doc["imageHeight"]) == (64, 48)
    assert [s["label"] for s in doc["shapes"]] == ["object/aurora", "brandname/borealis", "brandname/borealis"]
    assert [s["group_id"] for s in doc["shapes"]] == [1, 2, 2]
    assert {"label", "points", "group_id", "shape_type", "flags", "description"} <= set(doc["shapes"][0])
    # points fitted to labelme's rasteriser (labeling.formats.labelme_pixels), our exact vertices beside them
    assert doc["shapes"][0]["textpnp:points"] == [list(p) for p in SQUARE]
    assert all(isinstance(c, int) for p in doc["shapes"][0]["points"] for c in p)
    assert pillow_mask(doc["shapes"][0]["points"], 64, 48).sum() == 400


def test_multi_part_label_of_instance_zero_gets_its_own_group() -> None:
    v = view(labels=(ExportLabel(1, "object", None, 0, [SQUARE, TRI]), ExportLabel(2, "object", None, 0, [SQUARE])))
    groups = [s["group_id"] for s in labelme_document(v, "x.png")["shapes"]]
    assert groups[0] == groups[1] is not None and groups[2] is None


def test_yolo_lines_are_normalised_and_zero_based() -> None:
    lines = yolo_lines(view(), categories_for(CATALOG)).splitlines()
    assert len(lines) == 3
    first = lines[0].split()
    assert first[0] == "1"  # object/aurora is the second category (id 10001): classes are positions
    assert lines[1].split()[0] == "5"  # brandname/borealis, the sixth
    assert [float(v) for v in first[1:3]] == pytest.approx([10 / 64, 10 / 48], abs=1e-6)
    assert all(0 <= float(v) <= 1 for line in lines for v in line.split()[1:])


def test_cvat_xml_parses_with_polygons() -> None:
    root = ET.fromstring(cvat_xml([view()], categories_for(CATALOG), "train"))
    assert root.findtext("version") == "1.1"
    polygons = root.findall("./image/polygon")
    assert [p.get("label") for p in polygons] == ["object/aurora", "brandname/borealis", "brandname/borealis"]
    assert polygons[0].get("points") == "10.000,10.000;30.000,10.000;30.000,30.000;10.000,30.000"
    assert polygons[1].get("group_id") == polygons[2].get("group_id")


def test_semantic_maps_hold_product_classes() -> None:
    files = semantic_maps(view(), PRODUCTS)
    import io

    brand = np.asarray(Image.open(io.BytesIO(files["masks/brandname/s1/0001.png"])))
    obj = np.asarray(Image.open(io.BytesIO(files["masks/object/s1/0001.png"])))
    assert set(np.unique(brand)) == {0, 2}  # borealis is product 2
    assert obj.sum() == 400 and brand[10, 50] == 2
    assert "masks/instances/s1/0001/1_object.png" in files


def test_bop_pose_is_object_in_camera() -> None:
    T_world_cam: list[list[float]] = [[1, 0, 0, 100], [0, -1, 0, 0], [0, 0, -1, 700], [0, 0, 0, 1]]
    T_world_obj: list[list[float]] = [[1, 0, 0, 110], [0, 1, 0, 20], [0, 0, 1, 30], [0, 0, 0, 1]]
    v = ExportView(
        1,
        1,
        "s1",
        0,
        64,
        48,
        60,
        60,
        32,
        24,
        T_world_cam=T_world_cam,
        labels=(ExportLabel(1, "object", "aurora", 1, [SQUARE], visible_fraction=0.8),),
        objects=(ExportObject("aurora", 1, T_world_obj),),
    )
    records = bop_view(
        v, {"aurora": ProductModel("box", {"width": 20, "depth": 20, "height": 20})}, {"aurora": 1}, None
    )
    files = scene_files({0: records})
    gt = json.loads(files["scene_gt.json"])["0"][0]
    assert gt["obj_id"] == 1
    assert gt["cam_t_m2c"] == pytest.approx([10.0, -20.0, 670.0])
    info = json.loads(files["scene_gt_info.json"])["0"][0]
    assert info["px_count_visib"] == 400 and info["bbox_visib"] == [10, 10, 20, 20]
    assert json.loads(files["scene_camera.json"])["0"]["cam_K"][:3] == [60, 0.0, 31.5]  # OpenCV: centres at integers


def _png() -> bytes:
    import io

    out = io.BytesIO()
    Image.new("RGB", (64, 48)).save(out, format="PNG")
    return out.getvalue()


def test_failed_export_leaves_nothing(tmp_path: Path) -> None:
    def broken(_: ExportView) -> tuple[bytes, bytes | None]:
        raise OSError("disk gone")

    with pytest.raises(OSError), FolderSink(tmp_path / "out") as sink:
        write_export("coco", [view()], PRODUCTS, sink, broken)
    with pytest.raises(OSError), ZipSink(tmp_path / "out.zip") as zsink:
        write_export("coco", [view()], PRODUCTS, zsink, broken)
    assert list(tmp_path.iterdir()) == []


def test_zip_export_with_kfold_splits(tmp_path: Path) -> None:
    views = [view(i, scene_id=1 + i % 3) for i in range(1, 7)]
    splits = {"fold0_train": {1, 2}, "fold0_val": {3}}
    with ZipSink(tmp_path / "x.zip") as sink:
        manifest = write_export("coco", views, PRODUCTS, sink, lambda v: (_png(), None), splits)
    names = zipfile.ZipFile(tmp_path / "x.zip").namelist()
    assert "annotations/fold0_train.json" in names and "annotations/fold0_val.json" in names
    assert manifest["splits"] == {"fold0_train": 4, "fold0_val": 2}
    assert sum(n.startswith("images/") for n in names) == 6


def test_sink_refuses_escaping_paths(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="escapes"), FolderSink(tmp_path / "o") as sink:
        sink.write("../evil.txt", b"x")
    assert not (tmp_path / "evil.txt").exists()


def test_cvat_declares_its_attributes_and_carries_the_reading_direction() -> None:
    import xml.etree.ElementTree as ET

    from labeling.formats.model import ExportLabel, ExportView, categories_for
    from labeling.formats.others import cvat_xml

    square = [[(1.0, 1.0), (9.0, 1.0), (9.0, 5.0), (1.0, 5.0)]]
    brand = ExportLabel(1, "brandname", "aurora", 2, square, reading_deg=-170.5)
    obj = ExportLabel(2, "object", "aurora", 2, square)
    view = ExportView(1, 1, "s", 0, 16, 16, 10, 10, 8, 8, labels=(brand, obj))
    root = ET.fromstring(cvat_xml([view], categories_for([(1, "aurora")]), "t"))
    declared = {
        label.findtext("name"): [a.findtext("name") for a in label.iter("attribute")] for label in root.iter("label")
    }
    assert declared["brandname/aurora"] == [
        "instance",
        "textpnp:reading_deg",
        "textpnp:reading_guessed",
        "textpnp:visible_fraction",
    ]
    assert declared["object/aurora"] == ["instance", "textpnp:visible_fraction"]
    polygons = {p.get("label"): {a.get("name"): a.text for a in p.iter("attribute")} for p in root.iter("polygon")}
    assert polygons["brandname/aurora"] == {
        "instance": "2",
        "textpnp:reading_deg": "-170.5",
        "textpnp:reading_guessed": "false",
    }
    assert polygons["object/aurora"] == {"instance": "2"}
