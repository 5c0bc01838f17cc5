"""The load bench's data: one rendered synthetic dataset written into several fresh catalogs, the same in each.

Each catalog gets an admin (``bench``), the 20 demo products and a dataset of rendered scenes (the synthetic
generator: real colour and depth views with object / brand-name / barcode labels, synthetic drafts). Its views
are then dealt out so that no two people ever write to one view:

- each annotator gets views of their own (views with object labels);
- each reviewer gets views of their own whose object labels are pre-labeller drafts (``source=prelabel``,
  ``status=draft``, the synthetic object outline with a score), beside the synthetic brand-name and barcode
  drafts: the drafts a reviewer accepts;
- the rest are the pre-label pool: their object labels are deleted, so that the pre-label run that the bench
  starts during the load (on views without labels of its model's kind) writes there and nowhere else.

A small object model is trained on the first catalog (the training service, ``--steps`` optimiser steps, what
``textpnp prelabel train --steps N`` does) and its checkpoint imported into the others, so every catalog has the
same model for the pre-label run. Every scene is rendered once and written into every catalog in the same
order, so ids agree between catalogs.
"""

from __future__ import annotations

import logging
import random
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from sqlalchemy import func, select

from labeling.vocabulary import LabelKind, LabelSource, LabelStatus
from server.blobs import BlobStore
from server.db import migrate
from server.db.engine import Database
from server.db.enums import DatasetKind, ModelKind, Role
from server.db.models import Label, PrelabelModel, Scene, User, View
from server.schemas.datasets import DatasetCreate
from server.schemas.labels import LabelFields
from server.schemas.users import UserCreate
from server.services.datasets import create_dataset
from server.services.labels import add_labels, delete_label
from server.services.prelabel_models import import_model
from server.services.product_assets import install_demo_catalog
from server.services.synthetic import load_catalog, write_scene
from server.services.users import create_user
from synth.generate import GenerateRequest, render_scenes

log = logging.getLogger("load_seed")

PASSWORD = "load-bench-password"
DATASET = "load"


@dataclass(frozen=True)
class SeedPlan:
    scenes: int = 50
    views: int = 6
    objects: int = 3
    annotators: int = 50
    reviewers: int = 5
    views_per_annotator: int = 3
    views_per_reviewer: int = 8
    train_steps: int = 30
    seed: int = 0
    render_workers: int = 2


@dataclass
class Person:
    name: str
    role: str
    views: list[int]


@dataclass
class Seeded:
    """What the locust users and the bench need to know about one catalog."""

    dataset_id: int
    password: str
    people: list[Person]
    pool_views: list[int]
    model_id: int
    views: int
    labels: int
    drafts_to_review: int
    train_s_per_step: float
    admin_token: str = ""
    stats: dict[str, float] = field(default_factory=dict)

    def as_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class Catalog:
    url: str
    blob_dir: Path
    db: Database = field(init=False)
    blobs: BlobStore = field(init=False)
    admin_id: int = field(init=False)
    admin_token: str = field(init=False)
    dataset_id: int = field(init=False)

    def open(self) -> None:
        migrate.upgrade(self.url)
        self.db = Database(self.url)
        self.blobs = BlobStore(self.blob_dir)
        with self.db.write_session() as session:
            created = create_user(session, UserCreate(name="bench", role=Role.admin, password=PASSWORD))
            self.admin_id, self.admin_token = created.user.id, created.token
            install_demo_catalog(session, self.blobs)
            self.dataset_id = create_dataset(session, DatasetCreate(name=DATASET, kind=DatasetKind.virtual_train)).id
            session.commit()


def _object_views(db: Database, dataset_id: int) -> tuple[list[int], list[int]]:
    """The dataset's view ids with and without object labels, in id order."""
    with db.read_session() as session:
        ids = list(
            session.scalars(
                select(View.id)
                .join(Scene, Scene.id == View.scene_id)
                .where(Scene.dataset_id == dataset_id)
                .order_by(View.id)
            )
        )
        with_objects = set(
            session.scalars(select(Label.view_id).where(Label.view_id.in_(ids), Label.kind == LabelKind.object))
        )
    return [v for v in ids if v in with_objects], [v for v in ids if v not in with_objects]


def _deal(plan: SeedPlan, with_objects: list[int], without: list[int]) -> tuple[list[Person], list[int]]:
    rng = random.Random(plan.seed)
    order = list(with_objects)
    rng.shuffle(order)
    need = plan.annotators * plan.views_per_annotator + plan.reviewers * plan.views_per_reviewer
    if need > len(order):
        raise SystemExit(
            f"the dataset has {len(order)} views with object labels, the people need {need}: "
            "render more scenes (--scenes) or give fewer views each"
        )
    people = []
    taken = 0
    for k in range(plan.annotators):
        people.append(
            Person(f"annotator{k + 1:02d}", "annotator", sorted(order[taken : taken + plan.views_per_annotator]))
        )
        taken += plan.views_per_annotator
    for k in range(plan.reviewers):
        people.append(
            Person(f"reviewer{k + 1:02d}", "reviewer", sorted(order[taken : taken + plan.views_per_reviewer]))
        )
        taken += plan.views_per_reviewer
    return people, sorted(order[taken:] + without)


def _prepare(catalog: Catalog, people: list[Person], pool: list[int], rng: random.Random) -> int:
    """Users, the pool's object labels deleted, the reviewers' object labels turned into pre-labeller drafts;
    returns how many drafts the reviewers have to look at."""
    db = catalog.db
    with db.write_session() as session:
        for person in people:
            create_user(session, UserCreate(name=person.name, role=Role(person.role), password=PASSWORD))
        doomed = list(
            session.scalars(
                select(Label.id).where(Label.view_id.in_(pool), Label.kind == LabelKind.object).order_by(Label.id)
            )
        )
    with db.write_session() as session:
        admin = session.get(User, catalog.admin_id)
        assert admin is not None
        for label_id in doomed:
            delete_label(session, label_id, admin)
        for person in people:
            if person.role != "reviewer":
                continue
            for view_id in person.views:
                view = session.get(View, view_id)
                assert view is not None
                objects = list(
                    session.scalars(
                        select(Label).where(Label.view_id == view_id, Label.kind == LabelKind.object).order_by(Label.id)
                    )
                )
                drafts = [
                    LabelFields(
                        kind=LabelKind.object,
                        product_id=label.product_id,
                        instance=label.instance,
                        polygon=label.polygon,
                        source=LabelSource.prelabel,
                        status=LabelStatus.draft,
                        score=round(rng.uniform(0.7, 0.98), 3),
                    )
                    for label in objects
                ]
                for label in objects:
                    delete_label(session, label.id, admin)
                view = session.get(View, view_id)
                assert view is not None
                _, problems = add_labels(session, view, drafts, admin)
                if problems:
                    raise RuntimeError(f"view {view_id}: a pre-label draft was refused: {problems[0].message}")
                session.commit()
        reviewer_views = [v for p in people if p.role == "reviewer" for v in p.views]
        return int(
            session.scalar(
                select(func.count(Label.id)).where(Label.view_id.in_(reviewer_views), Label.status == LabelStatus.draft)
            )
            or 0
        )


def _train(catalog: Catalog, steps: int, seed: int) -> tuple[int, float]:
    """Train a small object model on the catalog's synthetic labels; returns its id and the seconds a step took."""
    from server.services.prelabel_train import TrainRequest, train_model

    request = TrainRequest(dataset_id=catalog.dataset_id, kind=ModelKind.object, steps=steps, seed=seed, name="load")
    result = train_model(catalog.db, catalog.blobs, request, catalog.admin_id, lambda _f, _m: True)
    return int(result["model_id"]), float(result["train_seconds"]) / request.optimiser_steps


def seed_catalogs(catalogs: list[Catalog], plan: SeedPlan, progress: Callable[[str], None] = log.info) -> list[Seeded]:
    """Render ``plan``'s scenes once and write them, the people, the drafts and a model into every catalog."""
    start = time.perf_counter()
    for catalog in catalogs:
        catalog.open()
    with catalogs[0].db.read_session() as session:
        products = load_catalog(session, catalogs[0].blobs)
    request = GenerateRequest(
        DATASET, plan.scenes, plan.views, plan.objects, augment=False, seed=plan.seed, workers=plan.render_workers
    )
    views = 0
    for done, record in enumerate(render_scenes(list(range(plan.scenes)), request, products), start=1):
        for catalog in catalogs:
            with catalog.db.write_session() as session:
                user = session.get(User, catalog.admin_id)
                assert user is not None
                written = write_scene(session, catalog.blobs, catalog.dataset_id, record, user)[0]
        views += written
        if done % 10 == 0 or done == plan.scenes:
            elapsed = time.perf_counter() - start
            progress(f"seed: {done}/{plan.scenes} scenes, {views} views rendered and written ({elapsed:.0f} s)")
    render_s = time.perf_counter() - start
    with_objects, without = _object_views(catalogs[0].db, catalogs[0].dataset_id)
    for catalog in catalogs[1:]:
        if _object_views(catalog.db, catalog.dataset_id) != (with_objects, without):
            raise RuntimeError("the catalogs' views differ: they must be seeded into fresh databases")
    people, pool = _deal(plan, with_objects, without)
    drafts = [_prepare(c, people, pool, random.Random(plan.seed)) for c in catalogs]
    progress(f"seed: {len(people)} people, {len(pool)} views in the pre-label pool, {drafts[0]} drafts to review")
    t0 = time.perf_counter()
    model_id, s_per_step = _train(catalogs[0], plan.train_steps, plan.seed)
    progress(f"seed: object model trained, {plan.train_steps} steps in {time.perf_counter() - t0:.0f} s")
    with catalogs[0].db.read_session() as session:
        model = session.get(PrelabelModel, model_id)
        assert model is not None
        checkpoint = catalogs[0].blobs.get(model.checkpoint_blob)
    model_ids = [model_id]
    for catalog in catalogs[1:]:
        with catalog.db.write_session() as session:
            admin = session.get(User, catalog.admin_id)
            model_ids.append(import_model(session, catalog.blobs, checkpoint, "load", admin, catalog.dataset_id).id)
            session.commit()
    out = []
    for catalog, mid, n_drafts in zip(catalogs, model_ids, drafts, strict=True):
        with catalog.db.read_session() as session:
            labels = int(session.scalar(select(func.count(Label.id))) or 0)
        out.append(
            Seeded(
                dataset_id=catalog.dataset_id,
                password=PASSWORD,
                people=people,
                pool_views=pool,
                model_id=mid,
                views=len(with_objects) + len(without),
                labels=labels,
                drafts_to_review=n_drafts,
                train_s_per_step=s_per_step,
                admin_token=catalog.admin_token,
                stats={"render_write_s": round(render_s, 1), "total_s": round(time.perf_counter() - start, 1)},
            )
        )
        catalog.db.dispose()
    return out
