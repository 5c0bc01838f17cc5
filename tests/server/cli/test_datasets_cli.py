"""``textpnp import``, ``export`` and ``eval`` as a user runs them."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select

from labeling.vocabulary import ProductShape, Subset
from server.db.engine import Database
from server.db.models import Scene
from server.schemas.products import ProductCreate
from server.schemas.scenes import SceneUpdate
from server.services.products import create_product
from server.services.scenes import update_scene
from tests.conftest import Run
from tests.server.services.test_import_export import SHAPES, labelme_folder


def _products(database: Database) -> None:
    with database.write_session() as session:
        for slug in ("aurora", "borealis"):
            create_product(
                session,
                ProductCreate(
                    slug=slug, shape=ProductShape.box, brand_text=slug, size_mm={"width": 1, "depth": 1, "height": 1}
                ),
            )


def test_import_export_eval_round(textpnp: Run, database: Database, tmp_path: Path) -> None:
    _products(database)
    source = labelme_folder(tmp_path / "in", scenes=2, views=2)
    dry = textpnp("import", "labelme", str(source), "--dataset", "bench", "--dry-run").stdout
    assert "would import 4 view(s)" in dry
    out = textpnp("import", "labelme", str(source), "--dataset", "bench").stdout
    assert "imported 4 view(s) with 4 barcode, 4 brandname, 8 object" in out
    with database.write_session() as session:
        for scene, subset in zip(
            session.scalars(select(Scene).order_by(Scene.id)).all(), (Subset.single_1, Subset.clutter_3), strict=True
        ):
            update_scene(session, scene.id, SceneUpdate(subset=subset))
    done = textpnp("export", "coco", "--dataset", "bench", "--out", str(tmp_path / "bench.zip"), "--kfold", "2")
    assert "4 view(s), 16 label(s)" in done.stdout
    coco = json.loads(zipfile.ZipFile(tmp_path / "bench.zip").read("annotations/fold0_val.json"))
    every = json.loads(zipfile.ZipFile(tmp_path / "bench.zip").read("annotations/fold0_train.json"))
    names = {c["id"]: c["name"] for c in coco["categories"]}

    def results(doc: dict[str, Any], view_ids: bool) -> list[dict[str, Any]]:
        """The file's brand names as results, with its own image ids or (``view_ids``) the views they show."""
        views = {image["id"]: image["textpnp:view_id"] for image in doc["images"]}
        return [
            {
                "image_id": views[a["image_id"]] if view_ids else a["image_id"],
                "category_id": a["category_id"],
                "segmentation": a["segmentation"],
                "score": 1.0,
            }
            for a in doc["annotations"]
            if names[a["category_id"]].startswith("brandname/")
        ]

    # image ids run from 1 in each split's file: the two files' ids overlap
    assert {i["id"] for i in coco["images"]} & {i["id"] for i in every["images"]}
    (tmp_path / "pred.json").write_text(json.dumps(results(coco, True) + results(every, True)))
    (tmp_path / "val.json").write_text(json.dumps(results(coco, False)))
    (tmp_path / "fold0_val.json").write_bytes(
        zipfile.ZipFile(tmp_path / "bench.zip").read("annotations/fold0_val.json")
    )
    val = textpnp(
        "eval", "segmentation", "--dataset", "bench", "--pred", str(tmp_path / "val.json"),
        "--categories", str(tmp_path / "fold0_val.json"), "--output", "json",
    ).stdout  # fmt: skip
    scored = {row["subset"]: row for row in json.loads(val)}
    val_views = {i["textpnp:view_id"] for i in coco["images"]}
    assert scored["all"]["visible"] == 4 and scored["all"]["low_iou"] == 4 - len(val_views) > 0
    table = textpnp("eval", "segmentation", "--dataset", "bench", "--pred", str(tmp_path / "pred.json")).stdout
    lines = {line.split()[0]: line.split() for line in table.splitlines()[2:]}
    assert set(lines) == {"single-1", "clutter-3", "all"}
    assert lines["single-1"][1:4] == ["1", "1.00", "2"]  # 1 scene, F-score 1.00, 2 visible brand names
    assert lines["all"][4:] == ["0", "(0%)", "1.00", "0.00"]
    as_json = json.loads(
        textpnp(
            "eval", "segmentation", "--dataset", "bench", "--pred", str(tmp_path / "pred.json"), "--output", "json"
        ).stdout
    )
    assert as_json[0]["subset"] == "single-1" and as_json[0]["mean_iou"] == 1.0
    (tmp_path / "empty.json").write_text("[]")
    missed = textpnp(
        "eval", "segmentation", "--dataset", "bench", "--pred", str(tmp_path / "empty.json"), "--output", "csv"
    ).stdout
    assert missed.splitlines()[1].startswith("single-1,1,0.0000,2,2,100.00")


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_cli_errors_are_one_line(textpnp: Run, database: Database, tmp_path: Path) -> None:
    unknown = textpnp("export", "coco", "--dataset", "nope", "--out", str(tmp_path / "x"), check=False)
    assert unknown.returncode == 1 and unknown.stderr.strip() == "error: dataset: no dataset named 'nope'"
    fmt = textpnp("export", "pascal", "--dataset", "nope", "--out", str(tmp_path / "x"), check=False)
    assert fmt.returncode == 1 and "FORMAT: must be one of" in fmt.stderr
    source = labelme_folder(tmp_path / "in", [{**SHAPES[0], "label": "mystery"}], scenes=1, views=2)
    bad = textpnp("import", "labelme", str(source), "--dataset", "x", check=False)
    assert bad.returncode == 1
    assert (
        "2 problem(s), nothing imported" in bad.stderr
        and "v0.json: shapes[0].label: unknown label 'mystery'" in bad.stderr
    )
    (tmp_path / "map.json").write_text('{"mystery": {"kind": "logo"}}')
    mapping = textpnp(
        "import", "labelme", str(source), "--dataset", "x", "--mapping", str(tmp_path / "map.json"), check=False
    )
    assert mapping.returncode == 1 and "kind must be one of" in mapping.stderr
