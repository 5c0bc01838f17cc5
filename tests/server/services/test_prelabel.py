"""Pre-labeller services on a rendered single-object dataset: training holds out whole scenes and records what
trained it, drafts on scenes the model never saw match their truth, runs store drafts on unlabelled views only,
resume after a cancel, and refuse bad input."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import select

from labeling.masks import iou, polygon_mask
from labeling.prelabel.nets import UNet
from labeling.prelabel.objects import ViewImages, predict_objects
from labeling.vocabulary import LabelKind, LabelSource, LabelStatus
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import DatasetKind, ModelKind, Role
from server.db.models import Label, PrelabelModel, Scene, SceneObject, User, View
from server.schemas.datasets import DatasetCreate
from server.schemas.prelabel import TrainIn
from server.services import prelabel_run
from server.services.datasets import create_dataset
from server.services.errors import Cancelled, InvalidInput, NotFound
from server.services.labels import delete_label
from server.services.prelabel_data import labelled_views, load_images
from server.services.prelabel_models import import_model, load_net
from server.services.prelabel_run import prelabel_dataset
from server.services.prelabel_train import DEFAULT_STEPS, TrainRequest, split_views, train_model


def _admin(database: Database) -> int:
    with database.read_session() as session:
        return int(session.scalar(select(User.id).where(User.role == Role.admin).order_by(User.id)) or 0)


def _always(fraction: float, message: str) -> bool:
    return True


def _unlabel(database: Database, every: int, only: set[int] | None = None) -> dict[int, np.ndarray]:
    """Delete the object labels of every ``every``-th view (of ``only``, when given); returns those views'
    ground-truth masks."""
    truth: dict[int, np.ndarray] = {}
    with database.write_session() as session:
        user = session.get(User, _admin(database))
        assert user is not None
        views = [v for v in session.scalars(select(View).order_by(View.id)) if only is None or v.id in only]
        for view in views[::every]:
            for label in session.scalars(select(Label).where(Label.view_id == view.id, Label.kind == LabelKind.object)):
                mask = polygon_mask(label.polygon, view.width, view.height)
                truth[view.id] = truth[view.id] | mask if view.id in truth else mask
                delete_label(session, label.id, user)
    return truth


def test_training_registers_a_model_with_its_labels_and_heldout_iou(
    database: Database, blobs: BlobStore, single_dataset: int
) -> None:
    seen: list[float] = []

    def report(fraction: float, message: str) -> bool:
        seen.append(fraction)
        return True

    request = TrainRequest(single_dataset, ModelKind.object, steps=12, holdout=0.2)
    result = train_model(database, blobs, request, _admin(database), report)
    assert seen == sorted(seen) and seen[-1] > 0.9
    with database.read_session() as session:
        model = session.get(PrelabelModel, result["model_id"])
        assert model is not None and model.kind is ModelKind.object and model.dataset_id == single_dataset
        train_views, held = set(model.metrics["train_views"]), set(model.metrics["heldout_views"])
        scene_of = dict(session.execute(select(View.id, View.scene_id)).all())
        held_scenes = {scene_of[v] for v in held}
        # 20% of the 6 scenes, rounded: one whole scene is held out, and none of its views trains
        assert model.metrics["heldout_scenes"] == sorted(held_scenes) and len(held_scenes) == 1
        assert held == {v for v, s in scene_of.items() if s in held_scenes}
        assert not {scene_of[v] for v in train_views} & held_scenes and len(train_views) == 36 - 6
        expected = session.scalars(
            select(Label.id).where(Label.view_id.in_(train_views), Label.kind == LabelKind.object).order_by(Label.id)
        ).all()
        assert model.trained_on == list(expected)
        assert model.metrics["uses_depth"] is True and model.config["in_channels"] == 6
        net = load_net(session, blobs, model.id)
        assert net.config.kind == "object"
        refs = [r for r in labelled_views(session, single_dataset, [LabelKind.object]) if r.id in held]
    # the recorded held-out IoU is the stored model's on exactly the held-out views
    scores = []
    assert isinstance(net, UNet)
    for ref, colour, depth in load_images(blobs, refs, True):
        found = predict_objects(net, [ViewImages(colour, depth, 1)])[0]
        truth = np.zeros((ref.height, ref.width), bool)
        for label in ref.labels:
            truth |= polygon_mask(label.polygon, ref.width, ref.height)
        pred = np.zeros_like(truth)
        for m in found:
            pred |= m.mask
        if truth.any() or pred.any():
            scores.append(iou(pred, truth))
    assert len(scores) == len(held)
    assert model.metrics["heldout_iou"] == pytest.approx(float(np.mean(scores)), abs=1e-6)


def test_a_request_naming_no_steps_trains_what_the_bench_measures() -> None:
    # the API's and the CLI's defaults pass through as None: the service picks the kind's default, which is what
    # bench/prelabel_bench.py trains and the README's figures report
    by_api = TrainRequest(**TrainIn(dataset_id=1).model_dump())
    assert by_api.steps is None and by_api.optimiser_steps == DEFAULT_STEPS[ModelKind.object] == 2000
    brand = TrainRequest(**TrainIn(dataset_id=1, kind=ModelKind.brandname).model_dump())
    assert brand.optimiser_steps == DEFAULT_STEPS[ModelKind.brandname] == 1500
    assert TrainRequest(1, steps=7).optimiser_steps == 7
    with pytest.raises(InvalidInput) as bad:
        TrainRequest(1, steps=0).check()
    assert bad.value.field == "steps"


def test_training_without_labels_is_refused(database: Database, blobs: BlobStore, single_dataset: int) -> None:
    with database.write_session() as session:
        empty = create_dataset(session, DatasetCreate(name="empty", kind=DatasetKind.real_train)).id
    with pytest.raises(InvalidInput) as err:
        train_model(database, blobs, TrainRequest(empty), _admin(database), _always)
    assert err.value.field == "dataset_id" and "no accepted or synthetic object labels" in err.value.message
    with pytest.raises(InvalidInput) as bad:
        train_model(database, blobs, TrainRequest(single_dataset, holdout=1.5), _admin(database), _always)
    assert bad.value.field == "holdout"
    with database.read_session() as session:
        assert session.scalars(select(PrelabelModel)).all() == []


def test_run_drafts_unlabelled_views_only_and_resumes(
    database: Database, blobs: BlobStore, single_dataset: int, object_checkpoint: bytes
) -> None:
    truth = _unlabel(database, every=2)
    with database.write_session() as session:
        model = import_model(session, blobs, object_checkpoint, "session model", None)
    result = prelabel_dataset(database, blobs, single_dataset, model.id, _admin(database), _always)
    assert result["views"] == len(truth) == 18
    with database.read_session() as session:
        drafts = session.scalars(select(Label).where(Label.source == LabelSource.prelabel)).all()
        assert {d.view_id for d in drafts} == set(truth)
        assert all(d.status is LabelStatus.draft and d.kind is LabelKind.object for d in drafts)
        assert all(d.score is not None and 0.5 <= d.score <= 1.0 for d in drafts)
        products = dict(session.execute(select(SceneObject.scene_id, SceneObject.product_id)).all())
        scene_of = dict(session.execute(select(View.id, View.scene_id)).all())
        assert all(d.product_id == products[scene_of[d.view_id]] for d in drafts)
    again = prelabel_dataset(database, blobs, single_dataset, model.id, _admin(database), _always)
    assert again["views"] == 0 and again["labels"] == 0


def test_drafts_on_scenes_the_model_never_saw_match_their_truth(
    database: Database, blobs: BlobStore, single_dataset: int, object_checkpoint: bytes
) -> None:
    """The session's checkpoint was trained with ``TrainRequest`` defaults on these same six scenes, written in the
    same order into a fresh database: the same scene ids, so the same scene split. Quality is asserted on the views
    of its held-out scene only: views of a scene it trained on would score memory, not pre-labelling."""
    with database.read_session() as session:
        names = session.scalars(select(Scene.name).order_by(Scene.id)).all()
        assert names == [f"scene-{n:05d}" for n in range(6)]
        refs = labelled_views(session, single_dataset, [LabelKind.object])
    trained, held = split_views(refs, TrainRequest(single_dataset, ModelKind.object))
    unseen = {r.id for r in held}
    assert len({r.scene_id for r in held}) == 1 and not unseen & {r.id for r in trained}
    truth = _unlabel(database, every=1, only=unseen)
    assert set(truth) == unseen
    with database.write_session() as session:
        model = import_model(session, blobs, object_checkpoint, "session model", None)
    result = prelabel_dataset(database, blobs, single_dataset, model.id, _admin(database), _always)
    assert result["views"] == len(unseen)
    with database.read_session() as session:
        views = {v.id: v for v in session.scalars(select(View).where(View.id.in_(unseen)))}
        drafts = session.scalars(select(Label).where(Label.source == LabelSource.prelabel)).all()
        found: dict[int, np.ndarray] = {}
        for d in drafts:
            mask = polygon_mask(d.polygon, views[d.view_id].width, views[d.view_id].height)
            found[d.view_id] = found[d.view_id] | mask if d.view_id in found else mask
    scores = [iou(found.get(v, np.zeros_like(truth[v])), truth[v]) for v in sorted(unseen)]
    assert np.mean(scores) > 0.8, scores


def test_cancelled_run_keeps_finished_chunks_and_resumes(
    database: Database, blobs: BlobStore, single_dataset: int, object_checkpoint: bytes, monkeypatch: pytest.MonkeyPatch
) -> None:
    truth = _unlabel(database, every=3)
    monkeypatch.setattr(prelabel_run, "CHUNK", 5)
    with database.write_session() as session:
        model = import_model(session, blobs, object_checkpoint, "session model", None)
    calls: list[str] = []

    def stop_after_first_chunk(fraction: float, message: str) -> bool:
        calls.append(message)
        return len(calls) < 2

    with pytest.raises(Cancelled, match="cancelled after 5 of 12 views"):
        prelabel_dataset(database, blobs, single_dataset, model.id, _admin(database), stop_after_first_chunk)
    with database.read_session() as session:
        done = set(session.scalars(select(Label.view_id).where(Label.source == LabelSource.prelabel)))
    assert len(done) == 5 and done < set(truth)
    rest = prelabel_dataset(database, blobs, single_dataset, model.id, _admin(database), _always)
    assert rest["views"] == len(truth) - 5
    with database.read_session() as session:
        assert set(session.scalars(select(Label.view_id).where(Label.source == LabelSource.prelabel))) == set(truth)


def test_a_model_of_the_wrong_kind_or_missing_is_refused(
    database: Database, blobs: BlobStore, single_dataset: int, object_checkpoint: bytes
) -> None:
    with database.write_session() as session:
        model = import_model(session, blobs, object_checkpoint, "session model", None)
    with database.read_session() as session, pytest.raises(InvalidInput, match="is of kind object, expected brandname"):
        load_net(session, blobs, model.id, ModelKind.brandname)
    with pytest.raises(NotFound):
        prelabel_dataset(database, blobs, single_dataset, 999, _admin(database), _always)
