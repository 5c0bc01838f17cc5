"""Our importers read our own exports back as they are laid out (a zip, a folder, the annotation file alone, every
split), and real files' small blemishes (vertices just past the border) are clipped and counted, not refused."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import select

from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Dataset, Label, Scene, User, View
from server.services.import_plan import BORDER_TOLERANCE_PX
from server.services.imports import ImportProblems, import_dataset
from tests.server.services.test_import_export import H, W, count, export, labelme_folder, run_import


def labels_of(database: Database, dataset: str) -> list[tuple[str, int, str, int, str]]:
    """(scene, view index, kind, instance, polygon rounded to 1e-3 px) of every label of ``dataset``, sorted."""
    with database.read_session() as session:
        rows = session.execute(
            select(Scene.name, View.index, Label.kind, Label.instance, Label.polygon)
            .join(View, View.id == Label.view_id)
            .join(Scene, Scene.id == View.scene_id)
            .join(Dataset, Dataset.id == Scene.dataset_id)
            .where(Dataset.name == dataset)
        ).all()
    out = []
    for scene, index, kind, instance, polygon in rows:
        rounded = json.dumps([[[round(x, 3), round(y, 3)] for x, y in part] for part in polygon])
        out.append((scene, index, str(kind), instance, rounded))
    return sorted(out)


def again(database: Database, blobs: BlobStore, user: User, fmt: str, path: Path, name: str) -> Any:
    with database.write_session() as session:
        return import_dataset(session, blobs, fmt, path, name, user)


@pytest.fixture
def imported(database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path) -> None:
    """A dataset ``imported`` of 2 scenes × 2 views with objects, brand names and a barcode."""
    run_import(database, blobs, admin_user, "labelme", labelme_folder(tmp_path / "in"))


@pytest.mark.usefixtures("imported")
@pytest.mark.parametrize("form", ["folder", "zip", "annotation file"])
def test_our_coco_export_imports_as_it_is_laid_out(
    database: Database, blobs: BlobStore, admin_user: User, tmp_path: Path, form: str
) -> None:
    out = tmp_path / "out"
    export(database, blobs, "coco", out)
    if form == "zip":
        path = Path(shutil.make_archive(str(tmp_path / "export"), "zip", out))
    elif form == "annotation file":
        (path,) = (out / "annotations").glob("*.json")
    else:
        path = out
    summary = again(database, blobs, admin_user, "coco", path, "back")
    assert summary.views == 4
    assert labels_of(database, "back") == labels_of(database, "imported")


@pytest.mark.usefixtures("imported")
def test_a_split_coco_export_imports_every_split(
    database: Database, blobs: BlobStore, admin_user: User, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    manifest = export(database, blobs, "coco", out, split="train=0.5,val=0.5", seed=1)
    splits = manifest["splits"]
    assert isinstance(splits, dict) and len([n for n, views in splits.items() if views]) == 2
    assert len(list((out / "annotations").glob("*.json"))) == 2
    summary = again(database, blobs, admin_user, "coco", out, "back")
    assert summary.views == 4
    assert labels_of(database, "back") == labels_of(database, "imported")


@pytest.mark.usefixtures("imported")
def test_our_labelme_export_imports_and_its_manifest_is_ignored_with_a_note(
    database: Database, blobs: BlobStore, admin_user: User, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    export(database, blobs, "labelme", out)
    assert (out / "export.json").is_file()
    summary = again(database, blobs, admin_user, "labelme", out, "back")
    assert summary.views == 4 and summary.skipped_files == ["export.json"]
    assert any("ignored 1 JSON file(s) of another kind: export.json" in line for line in summary.lines())
    assert labels_of(database, "back") == labels_of(database, "imported")


def test_vertices_just_past_the_border_are_clipped_and_counted_further_ones_refused(
    database: Database, blobs: BlobStore, admin_user: User, products: list[str], tmp_path: Path
) -> None:
    near = [[-1.0, 10.0], [30.0, 10.0], [30.0, H + 0.385], [10.0, H + 1.0]]  # three vertices within 2 px outside
    shapes = [{"label": "object/aurora", "points": near, "group_id": 1}]
    summary = run_import(database, blobs, admin_user, "labelme", labelme_folder(tmp_path / "near", shapes, 1, 1))
    assert summary.clipped_vertices == 3
    assert any(f"clipped 3 vertex(es) lying within {BORDER_TOLERANCE_PX:g} px" in line for line in summary.lines())
    ((*_, polygon),) = labels_of(database, "imported")
    ((a, b, c, d),) = json.loads(polygon)  # clipped onto the border; the others where the reader put them
    assert a[0] == 0.0 and c[1] == d[1] == float(H) and 0 < b[0] < W and 0 < b[1] < H
    far = [[10.0, 10.0], [30.0, 10.0], [W + 3.0, 30.0]]
    with pytest.raises(ImportProblems) as exc:
        run_import(
            database,
            blobs,
            admin_user,
            "labelme",
            labelme_folder(tmp_path / "far", [{"label": "object/aurora", "points": far, "group_id": 1}], 1, 1),
        )
    ((where, _),) = [(p.where, p.message) for p in exc.value.problems.items]
    assert where.endswith("v0.json: shapes[0].points")
    assert count(database, View) == 1
