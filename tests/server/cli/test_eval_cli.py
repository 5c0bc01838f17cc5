"""``textpnp eval segmentation`` end to end on a small benchmark: a perfect prediction scores perfectly in every
row, and ``textpnp prelabel predict`` writes every map where ``eval`` reads it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from sqlalchemy import select

from labeling.criteria import is_visible_brandname
from labeling.formats.model import prediction_map_path
from labeling.masks import polygon_mask
from labeling.vocabulary import LabelKind, LabelStatus, Subset
from server.db.engine import Database
from server.db.enums import Role
from server.db.models import Label, Product, Scene, User, View
from server.schemas.labels import LabelUpdate
from server.schemas.scenes import SceneUpdate
from server.services.labels import update_label
from server.services.scenes import update_scene
from server.services.views import delete_view
from tests.conftest import Run

pytestmark = pytest.mark.sqlite_only

SUBSETS = [
    Subset.single_1,
    Subset.duplicated_2,
    Subset.multiple_2,
    Subset.clutter_3,
    Subset.clutter_5,
    Subset.clutter_7,
]


def _benchmark(database: Database) -> None:
    """One scene per subset; the synthetic brand-name labels accepted as the benchmark's truth."""
    with database.write_session() as session:
        reviewer = session.scalars(select(User).where(User.role == Role.reviewer)).first()
        assert reviewer is not None
        scenes = session.scalars(select(Scene).order_by(Scene.id)).all()
        for scene, subset in zip(scenes, SUBSETS, strict=True):
            update_scene(session, scene.id, SceneUpdate(subset=subset))
        labels = session.execute(select(Label.id, Label.revision).where(Label.kind == LabelKind.brandname)).all()
        for label_id, revision in labels:
            update_label(session, label_id, LabelUpdate(revision=revision, status=LabelStatus.accepted), reviewer)
        session.commit()


def _perfect_maps(database: Database, root: Path) -> int:
    """The ground truth's own class maps (each visible brand name at its product's catalog position) at the
    shared path template; returns how many visible brand names they hold."""
    visible = 0
    with database.read_session() as session:
        position = {pid: i + 1 for i, pid in enumerate(session.scalars(select(Product.id).order_by(Product.id)))}
        views = session.execute(
            select(View.id, Scene.name, View.index, View.width, View.height).join(Scene, Scene.id == View.scene_id)
        ).all()
        for view_id, scene, index, width, height in views:
            classes = np.zeros((height, width), np.uint8)
            for polygon, product_id, fraction in session.execute(
                select(Label.polygon, Label.product_id, Label.visible_fraction).where(
                    Label.view_id == view_id, Label.kind == LabelKind.brandname, Label.status == LabelStatus.accepted
                )
            ).all():
                if product_id is not None and is_visible_brandname(fraction):
                    classes[polygon_mask(polygon, width, height)] = position[product_id]
                    visible += 1
            target = root / prediction_map_path(scene, index)
            target.parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(classes).save(target)
    return visible


def _rows(table: str) -> dict[str, list[str]]:
    return {line.split()[0]: line.split() for line in table.splitlines()[2:] if line.strip()}


def test_a_perfect_prediction_scores_perfectly_in_every_row(
    textpnp: Run, tmp_path: Path, database: Database, single_dataset: int
) -> None:
    _benchmark(database)
    maps = tmp_path / "perfect"
    visible = _perfect_maps(database, maps)
    done = textpnp("eval", "segmentation", "--dataset", "single", "--pred", str(maps), "--coco")
    assert "without a prediction map" not in done.stderr
    rows = _rows(done.stdout.split("COCO")[0])
    assert list(rows) == [s.value for s in SUBSETS] + ["all"]
    for name, row in rows.items():  # Benchmark Scene F-score Vis.BN Num. (%) Ave.IoU Δθ
        assert row[2] == "1.00" and row[4:] == ["0", "(0%)", "1.00", "0.00"], (name, row)
        assert row[1] == ("6" if name == "all" else "1")
    assert int(rows["all"][3]) == visible > 10
    assert "COCO segm brandname: AP 1.000" in done.stdout


def test_prelabel_predict_writes_every_map_eval_reads(
    textpnp: Run, tmp_path: Path, database: Database, single_dataset: int
) -> None:
    with database.write_session() as session:  # one view a scene keeps the net's CPU time short
        for view_id in session.scalars(select(View.id).where(View.index > 0)).all():
            delete_view(session, view_id)
    _benchmark(database)
    assert (
        "model 1:" in textpnp("prelabel", "train", "--dataset", "single", "--kind", "brandname", "--steps", "2").stdout
    )
    out = tmp_path / "maps"
    textpnp("prelabel", "predict", "--dataset", "single", "--model", "1", "--out", str(out))
    with database.read_session() as session:
        expected = {
            prediction_map_path(scene, index)
            for scene, index in session.execute(select(Scene.name, View.index).join(View, View.scene_id == Scene.id))
        }
    assert {p.relative_to(out).as_posix() for p in out.rglob("*.png")} == expected and len(expected) == 6
    done = textpnp("eval", "segmentation", "--dataset", "single", "--pred", str(out))
    assert "without a prediction map" not in done.stderr
    first = sorted(expected)[0]
    (out / first).unlink()
    again = textpnp("eval", "segmentation", "--dataset", "single", "--pred", str(out))
    assert f"warning: 1 view(s) without a prediction map, counted as misses: {first}" in again.stderr
