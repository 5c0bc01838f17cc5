"""``textpnp synth generate`` end to end: physics, rendering, labels written through the services, resume."""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace

import pytest
from sqlalchemy import func, select

from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import DatasetKind
from server.db.models import Dataset, Label, Product, Scene, SceneObject, User, View
from server.schemas.datasets import DatasetCreate
from server.services.datasets import create_dataset
from server.services.product_assets import install_demo_catalog
from server.services.synthetic import load_catalog
from synth.generate import GenerateRequest, render_scenes_in_order
from tests.conftest import Run
from tests.synthetic import Rendered

ARGS = ("--scenes", "2", "--views", "2", "--objects", "2", "--seed", "5")


def _state(database: Database) -> tuple[int, int, int, list[str | None]]:
    with database.read_session() as session:
        scenes = session.scalar(select(func.count()).select_from(Scene)) or 0
        views = session.scalar(select(func.count()).select_from(View)) or 0
        labels = session.scalar(select(func.count()).select_from(Label)) or 0
        digests = list(session.scalars(select(View.colour_blob).where(View.parent_view_id.is_(None)).order_by(View.id)))
    return scenes, views, labels, digests


def test_generate_writes_annotated_scenes_and_resumes(textpnp: Run, database: Database) -> None:
    textpnp("synth", "products", "demo")
    out = textpnp("synth", "generate", "--dataset", "virtual", *ARGS).stdout
    assert "2 scene(s) written (20 views)" in out
    scenes, views, labels, digests = _state(database)
    assert (scenes, views) == (2, 2 * 2 * 5)  # 2 base views + 4 blurred copies each
    with database.read_session() as session:
        sources = set(session.scalars(select(Label.source)))
        kinds = set(session.scalars(select(Label.kind)))
        children = session.scalars(select(View).where(View.parent_view_id.is_not(None))).all()
        objects = session.scalars(select(SceneObject)).all()
        assert {s.value for s in sources} == {"synthetic"} and "object" in {k.value for k in kinds}
        assert {c.augmentation for c in children} == {"motion_blur_1", "motion_blur_2", "defocus_1", "defocus_2"}
        assert len(objects) == 4 and all(o.T_world_obj and o.brand_facing for o in objects)
        base = session.scalars(select(View).where(View.parent_view_id.is_(None))).all()
        assert all(v.depth_blob and v.T_world_cam for v in base)
    assert labels > 0
    again = textpnp("synth", "generate", "--dataset", "virtual", *ARGS).stdout
    assert "0 scene(s) written" in again and "2 already there" in again
    assert _state(database)[:3] == (scenes, views, labels)
    more = textpnp(
        "synth", "generate", "--dataset", "virtual", "--scenes", "3", "--views", "2", "--objects", "2", "--seed", "5"
    ).stdout
    assert "1 scene(s) written" in more
    assert _state(database)[3][:4] == digests  # the first scenes are untouched


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_same_seed_same_dataset(textpnp: Run, database: Database) -> None:
    textpnp("synth", "products", "demo")
    textpnp("synth", "generate", "--dataset", "a", *ARGS, "--no-augment")
    textpnp("synth", "generate", "--dataset", "b", *ARGS, "--no-augment", "--workers", "2")
    with database.read_session() as session:
        rows = session.execute(
            select(Scene.dataset_id, View.index, View.colour_blob)
            .join(Scene, Scene.id == View.scene_id)
            .order_by(Scene.name, View.index)
        ).all()
        labels = session.execute(
            select(Scene.dataset_id, Scene.name, View.index, Label.kind, Label.instance, Label.area_px)
            .join(View, View.id == Label.view_id)
            .join(Scene, Scene.id == View.scene_id)
        ).all()
    by_dataset: dict[int, list[tuple[int, str | None]]] = {}
    for dataset_id, index, digest in rows:
        by_dataset.setdefault(dataset_id, []).append((index, digest))
    first, second = by_dataset.values()
    assert first == second  # identical images, whatever the number of workers
    la = sorted((n, i, k.value, inst, a) for d, n, i, k, inst, a in labels if d == min(by_dataset))
    lb = sorted((n, i, k.value, inst, a) for d, n, i, k, inst, a in labels if d == max(by_dataset))
    assert la == lb and la
    # and everything else stored: object poses, intrinsics, view poses, polygons, visible fractions
    assert _fingerprint(database, "a") == _fingerprint(database, "b")


def test_killed_run_leaves_no_partial_scene_and_resumes(textpnp: Run, database: Database, tmp_path) -> None:  # type: ignore[no-untyped-def]
    import os
    import signal
    import subprocess
    import time

    from tests.conftest import TEXTPNP

    textpnp("synth", "products", "demo")
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": database.url}
    args = [
        str(TEXTPNP),
        "synth",
        "generate",
        "--dataset",
        "v",
        "--scenes",
        "4",
        "--views",
        "6",
        "--objects",
        "2",
        "--seed",
        "9",
    ]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while _state(database)[0] < 1:  # wait for the first scene, then kill in the middle of the next ones
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    scenes, views, _, _ = _state(database)
    assert 1 <= scenes < 4
    assert views == scenes * 6 * 5  # every scene that is there is whole: 6 views + 4 blurred copies each
    done = textpnp(*args[1:]).stdout
    assert f"{4 - scenes} scene(s) written" in done and f"{scenes} already there" in done
    assert _state(database)[:2] == (4, 4 * 6 * 5)


@pytest.mark.sqlite_only  # what it checks does not depend on the database; the other tests cover PostgreSQL
def test_dask_cluster_gives_the_same_dataset_as_the_process_pool(textpnp: Run, database: Database) -> None:
    """`--scheduler` sends the same rendering tasks to a Dask cluster (here a local one with 2 worker processes)."""
    from distributed import LocalCluster

    textpnp("synth", "products", "demo")
    textpnp("synth", "generate", "--dataset", "pool", *ARGS, "--no-augment", "--workers", "2")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:  # type: ignore[no-untyped-call]
        out = textpnp(
            "synth", "generate", "--dataset", "dask", *ARGS, "--no-augment", "--scheduler", cluster.scheduler_address
        ).stdout
    assert "2 scene(s) written" in out
    with database.read_session() as session:
        rows = session.execute(
            select(Scene.dataset_id, Scene.name, View.index, View.colour_blob)
            .join(Scene, Scene.id == View.scene_id)
            .order_by(Scene.name, View.index)
        ).all()
    by_dataset: dict[int, list[tuple[str, int, str | None]]] = {}
    for dataset_id, name, index, digest in rows:
        by_dataset.setdefault(dataset_id, []).append((name, index, digest))
    pool, dask = by_dataset.values()
    assert pool == dask and len(pool) == 4
    bad = textpnp("synth", "generate", "--dataset", "x", "--scheduler", "tcp://127.0.0.1:1", check=False)
    assert bad.returncode == 1 and "scheduler: cannot reach" in bad.stderr


def _fingerprint(database: Database, dataset: str) -> str:
    """sha256 over everything the generator stored for ``dataset``: scenes and objects, every view's images (by
    digest), intrinsics and pose, and every label's kind, product, polygon, visible fraction, source and status
    (not what the label service derives from them); products by slug, not id."""
    with database.read_session() as session:
        slug = dict(session.execute(select(Product.id, Product.slug)).all())
        scenes = session.scalars(
            select(Scene).join(Dataset, Dataset.id == Scene.dataset_id).where(Dataset.name == dataset)
        ).all()
        out: list[object] = []
        for scene in sorted(scenes, key=lambda s: s.name):
            objects = sorted(
                (slug[o.product_id], o.instance, o.T_world_obj, o.brand_facing and o.brand_facing.value)
                for o in scene.objects
            )
            out.append((scene.name, scene.seed, objects))
            views = session.scalars(select(View).where(View.scene_id == scene.id).order_by(View.index)).all()
            index_of = {v.id: v.index for v in views}
            for v in views:
                intrinsics = (v.width, v.height, v.fx, v.fy, v.cx, v.cy)
                parent = index_of.get(v.parent_view_id) if v.parent_view_id else None
                out.append((v.index, v.colour_blob, v.depth_blob, v.augmentation, parent, intrinsics, v.T_world_cam))
                labels = session.scalars(select(Label).where(Label.view_id == v.id)).all()
                out.append(
                    sorted(
                        (
                            lb.kind.value,
                            lb.instance,
                            slug.get(lb.product_id) if lb.product_id else None,
                            json.dumps(lb.polygon),
                            lb.visible_fraction,
                            lb.source.value,
                            lb.status.value,
                        )
                        for lb in labels
                    )
                )
    return hashlib.sha256(json.dumps(out).encode()).hexdigest()


def test_a_refused_label_is_counted_and_the_rest_of_the_scene_written(
    database: Database, blobs: BlobStore, single_scenes: Rendered
) -> None:
    from dataclasses import replace

    from labeling.records import LabelRecord
    from labeling.vocabulary import LabelKind
    from server.services.product_assets import install_demo_catalog
    from server.services.synthetic import write_scene

    scene = single_scenes.scenes[0]
    first = scene.views[0]
    bowtie = LabelRecord(LabelKind.object, first.labels[0].instance, [[(10, 10), (50, 30), (50, 10), (10, 30)]])
    broken = replace(scene, views=(replace(first, labels=(*first.labels, bowtie)), *scene.views[1:]))
    with database.write_session() as session:
        install_demo_catalog(session, blobs)
        user = session.scalars(select(User).where(User.name == "admin")).one()
        dataset = create_dataset(session, DatasetCreate(name="broken", kind=DatasetKind.virtual_train))
        views, dropped = write_scene(session, blobs, dataset.id, broken, user)
    assert dropped == 1 and views == len(scene.views)
    with database.read_session() as session:
        stored = session.scalar(select(func.count()).select_from(Label)) or 0
    assert stored == sum(len(v.labels) for v in scene.views)  # everything but the bowtie


def test_in_order_rendering_yields_number_order_whatever_the_workers_and_stops_early(
    database: Database, blobs: BlobStore
) -> None:
    with database.write_session() as session:
        install_demo_catalog(session, blobs)
        catalog = load_catalog(session, blobs)
    one = GenerateRequest("o", 4, 1, 2, augment=False, seed=7)
    numbers = [5, 2, 9, 1]
    alone = list(render_scenes_in_order(numbers, one, catalog))
    pooled = render_scenes_in_order(numbers, replace(one, workers=2), catalog, ahead=2)
    first = next(pooled)
    pooled.close()  # the consumer stops early: what was still rendering is cancelled, the pool shut down
    assert [r.number for r in alone] == numbers
    assert first.number == 5 and first.views[0].colour_png == alone[0].views[0].colour_png
    assert [r.number for r in render_scenes_in_order(numbers, replace(one, workers=2), catalog)] == numbers
    with pytest.raises(ValueError, match="ahead: at least 1"):
        next(render_scenes_in_order(numbers, replace(one, workers=2), catalog, ahead=0))
