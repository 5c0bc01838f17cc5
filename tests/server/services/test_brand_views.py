"""The factored brand-name model trained through the service on rendered views streamed from the blob store."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import select

from labeling.prelabel.brand_crops import brand_view
from labeling.prelabel.brand_training import BrandTrainOptions, batches
from labeling.prelabel.nets import BrandModel
from labeling.vocabulary import LabelKind
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import ModelKind
from server.db.models import PrelabelModel, Product
from server.services.brand_views import StreamedBrandViews, labelled_brands
from server.services.errors import InvalidInput
from server.services.prelabel_data import labelled_views, load_images
from server.services.prelabel_models import load_net
from server.services.prelabel_train import TrainRequest, train_model


def _refs(database: Database, dataset_id: int) -> tuple[list, tuple[str, ...]]:  # type: ignore[type-arg]
    with database.read_session() as session:
        refs = labelled_views(session, dataset_id, (LabelKind.brandname, LabelKind.object))
        slugs = tuple(session.scalars(select(Product.slug).order_by(Product.id)))
    return refs, slugs


def test_streamed_views_give_the_batches_of_the_same_views_held_in_memory(
    database: Database, blobs: BlobStore, single_dataset: int
) -> None:
    refs, slugs = _refs(database, single_dataset)
    streamed = StreamedBrandViews(blobs, refs[:12], slugs, 0.5)
    memory = [
        brand_view(colour, labelled_brands(ref, slugs), 0.5, seed=ref.id)
        for ref, colour, _ in load_images(blobs, refs[:12], False)
    ]
    assert sum(len(v.instances) for v in memory) > 0  # the rendered views hold brand names with their readings
    options = BrandTrainOptions(steps=5, views_per_step=4, seed=3)
    count = 0
    for a, b in zip(batches(streamed, options), batches(memory, options), strict=True):
        assert np.array_equal(a.windows, b.windows) and np.array_equal(a.targets, b.targets)
        assert np.array_equal(a.patches, b.patches) and np.array_equal(a.classes, b.classes)
        count += 1
    assert count == 5


def test_brandname_training_registers_a_factored_model_that_loads_back(
    database: Database, blobs: BlobStore, single_dataset: int
) -> None:
    seen: list[float] = []

    def report(fraction: float, message: str) -> bool:
        seen.append(fraction)
        return True

    request = TrainRequest(single_dataset, ModelKind.brandname, steps=6, batch_size=4, holdout=0.2)
    result = train_model(database, blobs, request, None, report)
    with database.read_session() as session:
        model = session.get(PrelabelModel, result["model_id"])
        assert model is not None and model.metrics["steps"] == 6
        net = load_net(session, blobs, model.id, ModelKind.brandname)
        slugs = tuple(session.scalars(select(Product.slug).order_by(Product.id)))
    assert isinstance(net, BrandModel) and net.config.classes == slugs and net.config.out_channels == 1
    assert seen == sorted(seen) and seen[-1] >= 0.95


def test_a_gpu_asked_for_on_a_machine_without_one_is_refused() -> None:
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    with pytest.raises(InvalidInput) as err:
        TrainRequest(1, ModelKind.brandname, device="cuda").check()
    assert err.value.field == "device" and "no usable GPU" in err.value.message
    with pytest.raises(InvalidInput) as bad:
        TrainRequest(1, device="tpu-please").check()
    assert bad.value.field == "device"
