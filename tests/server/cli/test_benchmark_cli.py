"""``textpnp benchmark build`` makes the six subsets as the paper's (scaled down here), with one overhead view a
scene and accepted ground truth; a re-run adds nothing; ``benchmark status`` counts any benchmark dataset."""

from __future__ import annotations

import json

import pytest
from sqlalchemy import func, select

from labeling.vocabulary import BrandFacing, LabelStatus, Subset
from server.db.engine import Database
from server.db.models import Label, Scene, SceneObject, View
from tests.conftest import Run


@pytest.mark.sqlite_only
def test_a_scaled_build_has_the_papers_proportions_and_a_rerun_adds_nothing(textpnp: Run, database: Database) -> None:
    textpnp("synth", "products", "demo")
    first = textpnp("benchmark", "build", "--dataset", "bench", "--scale", "0.1", "--seed", "2").stdout
    assert "29 scene(s) written" in first
    status = json.loads(textpnp("benchmark", "status", "--dataset", "bench", "--json", "--scale", "0.1").stdout)
    assert {k: (v["scenes"], v["objects"]) for k, v in status.items()} == {
        "single-1": (5, 5),
        "duplicated-2": (9, 18),
        "multiple-2": (9, 18),
        "clutter-3": (2, 6),
        "clutter-5": (2, 10),
        "clutter-7": (2, 14),
    }
    for subset, row in status.items():
        paper = row["paper"]["visible_brandnames"]
        assert abs(row["visible_brandnames"] - paper) <= max(1, 0.1 * paper), (subset, row)
    with database.read_session() as session:
        per_scene_views = session.execute(
            select(func.count(View.id)).join(Scene, Scene.id == View.scene_id).group_by(Scene.id)
        ).scalars()
        assert set(per_scene_views) == {1}
        facings = session.execute(
            select(Scene.subset, SceneObject.brand_facing).join(SceneObject, SceneObject.scene_id == Scene.id)
        ).all()
        assert {f for s, f in facings if s in (Subset.single_1, Subset.duplicated_2, Subset.multiple_2)} == {
            BrandFacing.up
        }
        duplicated = session.execute(
            select(Scene.id, func.count(func.distinct(SceneObject.product_id)))
            .join(SceneObject, SceneObject.scene_id == Scene.id)
            .where(Scene.subset == Subset.duplicated_2)
            .group_by(Scene.id)
        ).all()
        assert {n for _, n in duplicated} == {1}
        multiple = session.execute(
            select(Scene.id, func.count(func.distinct(SceneObject.product_id)))
            .join(SceneObject, SceneObject.scene_id == Scene.id)
            .where(Scene.subset == Subset.multiple_2)
            .group_by(Scene.id)
        ).all()
        assert {n for _, n in multiple} == {2}
        assert set(session.scalars(select(Label.status).distinct())) == {LabelStatus.accepted}
        names = set(session.scalars(select(Scene.name)))
    assert "single-1-004" in names and "clutter-7-001" in names
    again = textpnp("benchmark", "build", "--dataset", "bench", "--scale", "0.1", "--seed", "2").stdout
    assert "0 scene(s) written" in again
    with database.read_session() as session:
        assert session.scalar(select(func.count()).select_from(Scene)) == 29


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_benchmark_errors_name_the_problem(textpnp: Run) -> None:
    textpnp("synth", "products", "demo")
    textpnp("synth", "generate", "--dataset", "train", "--scenes", "1", "--views", "1", "--no-augment")
    wrong = textpnp("benchmark", "build", "--dataset", "train", "--scale", "0.1", check=False)
    assert wrong.returncode == 1 and "'train' is a virtual_train dataset, not a benchmark" in wrong.stderr
    scale = textpnp("benchmark", "build", "--dataset", "b", "--scale", "2", check=False)
    assert scale.returncode == 1 and "scale" in scale.stderr
    unknown = textpnp("benchmark", "build", "--dataset", "b", "--products", "nope", check=False)
    assert unknown.returncode == 1 and "products: not textured products of the catalog: nope" in unknown.stderr
    workers = textpnp("benchmark", "build", "--dataset", "b", "--workers", "0", check=False)
    assert workers.returncode == 2 and "--workers" in workers.stderr
    missing = textpnp("benchmark", "status", "--dataset", "absent", check=False)
    assert missing.returncode == 1 and "absent" in missing.stderr
