"""The placement trials in the catalog: a run is opened once and resumed after, a trial is stored once (never a
duplicate), its key frames land in the blob store, and a record that does not fit its benchmark is refused.

The builders here (:func:`build_bench`, :func:`make_record`) also serve the report, API, CLI and page tests.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import pytest
from PIL import Image
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from labeling.vocabulary import BrandFacing, Environment, ProductShape, Subset
from robot.trial_record import STAGES, Method, Stage, Transition, TrialRecord
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import DatasetKind
from server.db.models import Product, Trial, TrialRun, User
from server.schemas.datasets import DatasetCreate
from server.schemas.products import ProductCreate
from server.schemas.scenes import SceneCreate, SceneObjectIn
from server.services.datasets import create_dataset, delete_dataset
from server.services.errors import Conflict, InvalidInput
from server.services.products import create_product
from server.services.scenes import create_scene
from server.services.trials_store import finish_run, finished, open_run, store_trial
from server.services.trials_views import trial_detail

# per subset, its scenes; per scene, its objects' (product index, brand facing)
SMALL: Mapping[Subset, Sequence[Sequence[tuple[int, str]]]] = {
    Subset.single_1: [[(0, "up")], [(1, "up")]],
    Subset.duplicated_2: [[(0, "up"), (0, "up")]],
    Subset.clutter_3: [[(0, "up"), (1, "down"), (0, "down")]],
}


@dataclass(frozen=True)
class Obj:
    scene_id: int
    scene: str
    instance: int
    product_id: int
    product: str
    subset: Subset
    brand_facing: str


@dataclass(frozen=True)
class Bench:
    name: str
    dataset_id: int
    objects: list[Obj]

    def of(self, subset: Subset, facing: str | None = None) -> list[Obj]:
        return [o for o in self.objects if o.subset is subset and (facing is None or o.brand_facing == facing)]


def build_bench(
    session: Session, name: str = "bench", layout: Mapping[Subset, Sequence[Sequence[tuple[int, str]]]] = SMALL
) -> Bench:
    """A benchmark dataset ``name`` with scenes laid out as ``layout``, made through the services (no rendering);
    products aurora and borealis are created when missing. Committed."""
    products = []
    for slug in ("aurora", "borealis"):
        row = session.scalar(select(Product).where(Product.slug == slug))
        if row is None:
            data = ProductCreate(
                slug=slug,
                shape=ProductShape.box,
                brand_text=slug.upper(),
                size_mm={"width": 140, "depth": 80, "height": 60},
            )
            row = create_product(session, data)
        products.append(row)
    dataset = create_dataset(session, DatasetCreate(name=name, kind=DatasetKind.benchmark))
    objects = []
    for subset, scenes in layout.items():
        for k, placed in enumerate(scenes):
            scene_name = f"{subset.value}-{k:03d}"
            scene = create_scene(
                session,
                SceneCreate(
                    dataset_id=dataset.id,
                    name=scene_name,
                    environment=Environment.virtual,
                    subset=subset,
                    objects=[
                        SceneObjectIn(product_id=products[p].id, instance=i + 1, brand_facing=BrandFacing(f))
                        for i, (p, f) in enumerate(placed)
                    ],
                ),
            )
            for i, (p, f) in enumerate(placed):
                objects.append(Obj(scene.id, scene_name, i + 1, products[p].id, products[p].slug, subset, f))
    session.commit()
    return Bench(name, dataset.id, objects)


def png(colour: tuple[int, int, int] = (200, 40, 40), size: tuple[int, int] = (32, 24)) -> bytes:
    out = io.BytesIO()
    Image.new("RGB", size, colour).save(out, format="PNG")
    return out.getvalue()


def make_record(
    obj: Obj,
    method: Method,
    outcomes: Mapping[Stage, bool | None] | Sequence[bool | None] | None = None,
    *,
    retry: bool = False,
    perception: str = "truth",
    attempted: bool | None = None,
    keyframes: bool = False,
    seed: int = 7,
) -> TrialRecord:
    """A record of ``method`` on ``obj``: ``outcomes`` per stage (a sequence in :data:`STAGES` order) or, when
    None, all stages succeeded; ``attempted`` defaults to False for the baseline on a brand-down object."""
    stages = STAGES[method]
    if attempted is None:
        attempted = not (method is Method.baseline and obj.brand_facing == "down")
    if not attempted:
        chosen: dict[Stage, bool | None] = dict.fromkeys(stages)
    elif outcomes is None:
        chosen = dict.fromkeys(stages, True)
    elif isinstance(outcomes, Mapping):
        chosen = dict(outcomes)
    else:
        chosen = dict(zip(stages, outcomes, strict=True))
    placed = chosen.get(Stage.place) is True
    return TrialRecord(
        method=method,
        scene=obj.scene,
        instance=obj.instance,
        product_slug=obj.product,
        subset=obj.subset.value,
        brand_facing=obj.brand_facing,
        bin="A1",
        seed=seed,
        perception=perception,
        attempted=attempted,
        outcomes=chosen,
        retry=retry,
        transitions=(
            Transition(0.0, "perceive", "plan", "brand name seen"),
            Transition(0.4, "plan", "pick", "grasp planned"),
            Transition(1.5, "pick", "place", "held"),
        ),
        traces={"gripper": [[0.0, 0.0], [1.0, 1.0], [2.0, 1.0]]},
        seconds={"perceive": 0.05, "plan": 0.01, "pick": 0.2},
        sim_seconds=2.5,
        final_T_world_obj=[[1, 0, 0, 400], [0, 1, 0, 100], [0, 0, 1, 300], [0, 0, 0, 1]],
        final_place="A1" if placed else "floor",
        failure=None if placed else "dropped during the lift",
        keyframes={"place": png((0, 0, 200)), "perceive": png((200, 0, 0)), "lift": png((0, 200, 0))}
        if keyframes
        else {},
    )


def store_all(
    session: Session, blobs: BlobStore, run: TrialRun, records: Sequence[tuple[Obj, TrialRecord]]
) -> list[Trial]:
    """Store each (object, record) and commit."""
    rows = [store_trial(session, blobs, run, o.scene_id, o.product_id, r) for o, r in records]
    session.commit()
    return rows


def _admin(session: Session) -> User:
    user = session.scalar(select(User).where(User.name == "admin"))
    assert user is not None
    return user


def test_a_run_is_opened_once_and_resumed_with_the_same_parameters(database: Database) -> None:
    with database.write_session() as session:
        build_bench(session)
        first = open_run(session, "bench", "baseline", "truth", None, 3, {"name": "paper"}, _admin(session))
        session.commit()
        again = open_run(session, "bench", Method.baseline, "truth", None, 3, {"name": "paper"}, None)
        other_seed = open_run(session, "bench", Method.baseline, "truth", None, 4, None, None)
        active = open_run(session, "bench", Method.active, "truth", None, 3, None, None)
        session.commit()
        assert again.id == first.id
        assert len({first.id, other_seed.id, active.id}) == 3
        # NULL model ids never collide in the unique constraint: the service (and the partial index) must
        assert session.scalar(select(func.count()).select_from(TrialRun)) == 3
        assert first.cell == {"name": "paper"} and first.created_by_id is not None and first.finished_at is None
        with pytest.raises(InvalidInput) as cell:
            open_run(session, "bench", "baseline", "truth", None, 3, {"name": "other"}, None)
        assert cell.value.field == "cell"
        assert finish_run(session, first.id).finished_at is not None


def test_the_database_refuses_a_second_run_without_a_model(database: Database) -> None:
    """The partial unique index: what the service relies on when two runners open the same run at once."""
    with database.write_session() as session:
        bench = build_bench(session)
        for _ in range(2):
            session.add(TrialRun(dataset_id=bench.dataset_id, method=Method.active, perception="fcn", seed=1))
        with pytest.raises(IntegrityError):
            session.flush()


def test_open_run_names_what_is_wrong(database: Database) -> None:
    with database.write_session() as session:
        build_bench(session)
        create_dataset(session, DatasetCreate(name="train", kind=DatasetKind.virtual_train))
        cases = [
            (("train", "baseline", "truth", None, 0), "benchmark", "is a virtual_train dataset, not a benchmark"),
            (("absent", "baseline", "truth", None, 0), "benchmark", "no dataset named 'absent'"),
            (("bench", "both", "truth", None, 0), "method", "one of baseline, active"),
            (("bench", "active", "lidar", None, 0), "perception", "one of truth, fcn"),
            (("bench", "active", "truth", 1, 0), "model_id", "ground-truth perception uses no model"),
            (("bench", "active", "fcn", 999, 0), "model_id", "model 999 does not exist"),
            (("bench", "active", "fcn", None, -1), "seed", "an integer in [0, 2147483647]"),
        ]
        for (benchmark, method, perception, model_id, seed), field, message in cases:
            with pytest.raises(InvalidInput) as err:
                open_run(session, benchmark, method, perception, model_id, seed, None, None)
            assert err.value.field == field and message in err.value.message, err.value.message


def test_a_trial_is_stored_once_with_its_keyframes_as_blobs(database: Database, blobs: BlobStore) -> None:
    with database.write_session() as session:
        bench = build_bench(session)
        run = open_run(session, "bench", "active", "truth", None, 0, None, None)
        obj = bench.of(Subset.clutter_3, "down")[0]
        failed = make_record(obj, Method.active, [True, False, None], keyframes=True)
        (trial,) = store_all(session, blobs, run, [(obj, failed)])
        assert trial.outcomes == {"first_pick": True, "second_pick": False, "place": None}
        assert not trial.succeeded and trial.attempted and trial.brand_facing is BrandFacing.down
        assert set(trial.keyframes) == {"perceive", "lift", "place"}
        assert blobs.get(trial.keyframes["place"]) == png((0, 0, 200))
        assert finished(session, run.id) == {(obj.scene_id, obj.instance, False)}

        with pytest.raises(Conflict) as twice:
            store_trial(session, blobs, run, obj.scene_id, obj.product_id, failed)
        assert f"run {run.id} already has the trial of scene 'clutter-3-000' object {obj.instance}" in str(twice.value)
        # the refusal left the transaction usable: the retry of the failed item goes in beside it
        retry = make_record(obj, Method.active, retry=True)
        store_trial(session, blobs, run, obj.scene_id, obj.product_id, retry)
        session.commit()
        assert finished(session, run.id) == {(obj.scene_id, obj.instance, False), (obj.scene_id, obj.instance, True)}
        assert session.scalar(select(func.count()).select_from(Trial)) == 2
        with pytest.raises(Conflict):
            store_trial(session, blobs, run, obj.scene_id, obj.product_id, retry)

        placed = bench.of(Subset.single_1)[0]
        store_all(session, blobs, run, [(placed, make_record(placed, Method.active))])
        with pytest.raises(InvalidInput) as nothing_to_retry:
            store_trial(
                session, blobs, run, placed.scene_id, placed.product_id, make_record(placed, Method.active, retry=True)
            )
        assert nothing_to_retry.value.field == "retry" and "was placed" in nothing_to_retry.value.message


def test_the_database_refuses_a_duplicate_trial_the_look_up_missed(database: Database, blobs: BlobStore) -> None:
    """The unique (run, scene, instance, retry): two rows written past the service are refused by the database."""
    with database.write_session() as session:
        bench = build_bench(session)
        run = open_run(session, "bench", "baseline", "truth", None, 0, None, None)
        obj = bench.objects[0]
        for _ in range(2):
            session.add(
                Trial(
                    run_id=run.id,
                    scene_id=obj.scene_id,
                    instance=obj.instance,
                    product_id=obj.product_id,
                    subset=obj.subset,
                    brand_facing=BrandFacing.up,
                    bin="A1",
                    attempted=True,
                    outcomes={},
                    succeeded=False,
                    seed=0,
                )
            )
        with pytest.raises(IntegrityError):
            session.flush()


def test_a_killed_run_resumes_and_ends_with_one_trial_per_object(database: Database, blobs: BlobStore) -> None:
    with database.write_session() as session:
        bench = build_bench(session)
        run = open_run(session, "bench", "baseline", "truth", None, 5, None, None)
        store_all(session, blobs, run, [(o, make_record(o, Method.baseline)) for o in bench.objects[:3]])
        run_id = run.id
    # "killed": a new process opens the run again and skips what is stored
    with database.write_session() as session:
        resumed = open_run(session, "bench", "baseline", "truth", None, 5, None, None)
        assert resumed.id == run_id
        done = finished(session, resumed.id)
        assert len(done) == 3
        todo = [o for o in bench.objects if (o.scene_id, o.instance, False) not in done]
        store_all(session, blobs, resumed, [(o, make_record(o, Method.baseline)) for o in todo])
        keys = session.execute(select(Trial.scene_id, Trial.instance).where(Trial.run_id == run_id)).all()
        assert sorted(keys) == sorted((o.scene_id, o.instance) for o in bench.objects)


def test_a_record_that_does_not_fit_its_benchmark_is_refused(database: Database, blobs: BlobStore) -> None:
    with database.write_session() as session:
        bench = build_bench(session)
        other = build_bench(session, "other")
        run = open_run(session, "bench", "baseline", "truth", None, 0, None, None)
        up = bench.of(Subset.single_1)[0]
        down = bench.of(Subset.clutter_3, "down")[0]
        good = make_record(up, Method.baseline)
        nan_trace = make_record(up, Method.baseline)
        object.__setattr__(nan_trace, "traces", {"gripper": [[0.0, float("nan")]]})
        not_png = make_record(up, Method.baseline)
        object.__setattr__(not_png, "keyframes", {"lift": b"GIF89a"})
        bad_pose = make_record(up, Method.baseline)
        object.__setattr__(bad_pose, "final_T_world_obj", [[1, 0, 0], [0, 1, 0]])
        cases = [
            (other.objects[0].scene_id, up.product_id, good, "scene_id"),
            (up.scene_id, up.product_id + 1, good, "product_id"),
            (down.scene_id, down.product_id, make_record(up, Method.baseline), "scene"),
            (up.scene_id, up.product_id, make_record(up, Method.active), "method"),
            (up.scene_id, up.product_id, make_record(up, Method.baseline, perception="fcn"), "perception"),
            (up.scene_id, up.product_id, nan_trace, "traces.gripper[0]"),
            (up.scene_id, up.product_id, not_png, "keyframes.lift"),
            (up.scene_id, up.product_id, bad_pose, "final_T_world_obj"),
        ]
        facing = make_record(down, Method.baseline, attempted=True, outcomes=[False, None])
        object.__setattr__(facing, "brand_facing", "up")
        cases.append((down.scene_id, down.product_id, facing, "brand_facing"))
        for scene_id, product_id, record, field in cases:
            with pytest.raises(InvalidInput) as err:
                store_trial(session, blobs, run, scene_id, product_id, record)
            assert err.value.field == field, (field, err.value.message)
        assert finished(session, run.id) == set()


def test_trial_detail_lists_the_log_and_keyframes_in_moment_order(database: Database, blobs: BlobStore) -> None:
    with database.write_session() as session:
        bench = build_bench(session)
        run = open_run(session, "bench", "baseline", "truth", None, 0, None, None)
        obj = bench.of(Subset.duplicated_2)[1]
        (trial,) = store_all(session, blobs, run, [(obj, make_record(obj, Method.baseline, keyframes=True))])
        detail = trial_detail(session, trial.id)
    assert [k.moment for k in detail.keyframes] == ["perceive", "lift", "place"]
    assert detail.keyframes[0].url == f"/api/v1/trials/{trial.id}/keyframes/perceive"
    assert [(t.source, t.target) for t in detail.transitions] == [
        ("perceive", "plan"),
        ("plan", "pick"),
        ("pick", "place"),
    ]
    assert detail.scene == "duplicated-2-000" and detail.instance == 2 and detail.product == "aurora"
    assert detail.method is Method.baseline and detail.perception == "truth" and detail.succeeded
    assert detail.traces == {"gripper": [[0.0, 0.0], [1.0, 1.0], [2.0, 1.0]]}


def test_deleting_the_benchmark_deletes_its_runs_and_trials(database: Database, blobs: BlobStore) -> None:
    with database.write_session() as session:
        bench = build_bench(session)
        run = open_run(session, "bench", "baseline", "truth", None, 0, None, None)
        store_all(session, blobs, run, [(o, make_record(o, Method.baseline)) for o in bench.objects])
        delete_dataset(session, bench.dataset_id)
        assert session.scalar(select(func.count()).select_from(TrialRun)) == 0
        assert session.scalar(select(func.count()).select_from(Trial)) == 0
