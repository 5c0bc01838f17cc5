"""Training a pre-labeller on a dataset's labelled views, as a job: load, train, score on held-out views, register.

No transaction is held while training: the views are read first, the model is written at the end.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import select

from labeling.masks import iou, polygon_mask
from labeling.prelabel.brand_training import BrandTrainOptions, steps_for_epochs, train_brand_model
from labeling.prelabel.brandnames import segment_brandnames
from labeling.prelabel.inputs import DEPTH_CHANNELS, object_input, object_target
from labeling.prelabel.nets import Net, NetConfig, UNet
from labeling.prelabel.objects import ViewImages, predict_objects
from labeling.prelabel.training import Sample, TrainingCancelled, TrainOptions, train
from labeling.splits import split_by_scene
from labeling.vocabulary import LabelKind
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import ModelKind
from server.db.models import Product, User
from server.services.brand_views import StreamedBrandViews
from server.services.datasets import get_dataset
from server.services.errors import Cancelled, InvalidInput
from server.services.prelabel_data import ViewRef, labelled_views, load_images
from server.services.prelabel_models import register_model

log = logging.getLogger(__name__)
Report = Callable[[float, str], bool]

OBJECT_SCALE = 0.25  # 640 × 480 seen at 160 × 120
OBJECT_BASE = 12  # as accurate as 16 base channels here (IoU 0.970 both, 50 labels), 1.5× faster
OBJECT_MAPS = 2  # object vs background, and the instances' boundary bands (separate touching objects)
BRAND_SCALE = 0.5  # brand names are ~15 px high at full resolution: keep 7
BRAND_BASE = 8  # the upright-text segmenter's base channels
BRAND_LEVELS = 4
BRAND_CLASSIFIER_BASE = 16  # the patch classifier's
# optimiser steps when a request names neither steps nor epochs: an object net needs about 2000 to learn the
# boundaries between touching objects (bench/prelabel_bench.py measures this default); the factored brand-name
# model 1500 steps of 8 views (bench/brandname_bench.py measures this default)
DEFAULT_STEPS = {ModelKind.object: 2000, ModelKind.brandname: 1500}
MIN_HOLDOUT_VIEWS = 5  # below this many labelled views (or with one scene) every view trains


def check_device(device: str) -> None:
    """Refuse a torch device this machine cannot train on (``cpu``, or ``cuda`` / ``cuda:N`` with a GPU)."""
    import torch

    try:
        parsed = torch.device(device)
    except RuntimeError:
        raise InvalidInput("device", f"not a torch device: {device!r} (cpu or cuda)") from None
    if parsed.type not in ("cpu", "cuda"):
        raise InvalidInput("device", f"must be cpu or cuda, got {device!r}")
    if parsed.type == "cuda" and not torch.cuda.is_available():
        raise InvalidInput("device", "CUDA was asked for but this machine has no usable GPU")


@dataclass(frozen=True)
class TrainRequest:
    """What to train. ``epochs`` overrides ``steps`` (optimiser steps of ``batch_size`` views; None: the kind's
    ``DEFAULT_STEPS``); ``holdout`` is the
    fraction of the labelled views' *scenes* whose views are kept out of training to score the model (at least one
    scene when above 0; a scene never trains and scores both); ``max_views`` caps the training views."""

    dataset_id: int
    kind: ModelKind = ModelKind.object
    epochs: int | None = None
    steps: int | None = None
    batch_size: int = 8
    holdout: float = 0.1
    max_views: int | None = None
    seed: int = 0
    depth: bool = True
    name: str | None = None
    device: str = "cpu"

    def check(self) -> None:
        check_device(self.device)
        if self.epochs is not None and self.epochs < 1:
            raise InvalidInput("epochs", "must be at least 1")
        if self.steps is not None and self.steps < 1:
            raise InvalidInput("steps", "must be at least 1")
        if not 1 <= self.batch_size <= 64:
            raise InvalidInput("batch_size", "must lie in [1, 64]")
        if not 0.0 <= self.holdout < 1.0:
            raise InvalidInput("holdout", "is a fraction in [0, 1)")
        if self.max_views is not None and self.max_views < 1:
            raise InvalidInput("max_views", "must be at least 1")

    @property
    def optimiser_steps(self) -> int:
        """``steps``, or the kind's default when unset."""
        return self.steps if self.steps is not None else DEFAULT_STEPS[self.kind]


def _truth(ref: ViewRef, kind: LabelKind) -> NDArray[np.bool_]:
    mask = np.zeros((ref.height, ref.width), bool)
    for label in ref.labels:
        if label.kind is kind and (kind is LabelKind.object or label.meets_criterion):
            mask |= polygon_mask(label.polygon, ref.width, ref.height)
    return mask


def _instance_masks(ref: ViewRef) -> list[NDArray[np.bool_]]:
    """The view's object labels, one mask each (a label is one instance, its parts one object)."""
    return [polygon_mask(lb.polygon, ref.width, ref.height) for lb in ref.labels if lb.kind is LabelKind.object]


def _brand_masks(ref: ViewRef, classes: tuple[str, ...]) -> list[tuple[int, NDArray[np.bool_]]]:
    index = {slug: i + 1 for i, slug in enumerate(classes)}
    return [
        (index[label.product], polygon_mask(label.polygon, ref.width, ref.height))
        for label in ref.labels
        if label.kind is LabelKind.brandname and label.meets_criterion and label.product in index
    ]


def split_views(refs: list[ViewRef], request: TrainRequest) -> tuple[list[ViewRef], list[ViewRef]]:
    """Training and held-out views, split by scene (``labeling.splits``): views of one scene look alike, so a
    held-out view whose scene also trained the model would score memory, not generalisation."""
    scenes = sorted({r.scene_id for r in refs})
    held_scenes: set[int] = set()
    if request.holdout > 0 and len(refs) >= MIN_HOLDOUT_VIEWS and len(scenes) >= 2:
        count = min(max(1, round(request.holdout * len(scenes))), len(scenes) - 1)
        fraction = count / len(scenes)
        held_scenes = split_by_scene(scenes, {"heldout": fraction, "train": 1.0 - fraction}, request.seed)["heldout"]
    held_out = [r for r in refs if r.scene_id in held_scenes]
    rest = [r for r in refs if r.scene_id not in held_scenes]
    rng = np.random.default_rng(request.seed)
    rest = [rest[i] for i in rng.permutation(len(rest))]
    if request.max_views is not None:
        rest = rest[: request.max_views]
    return rest, held_out


def _heldout_iou(net: Net, kind: ModelKind, views: list[tuple[ViewRef, Any, Any]]) -> float | None:
    scores = []
    for ref, colour, depth in views:
        if kind is ModelKind.object:
            assert isinstance(net, UNet)
            found = predict_objects(net, [ViewImages(colour, depth, len(ref.objects) or None)])[0]
            truth = _truth(ref, LabelKind.object)
        else:
            found = segment_brandnames(net, colour)  # type: ignore[assignment]
            truth = _truth(ref, LabelKind.brandname)
        pred = np.zeros_like(truth)
        for m in found:
            pred |= m.mask
        if truth.any() or pred.any():
            scores.append(iou(pred, truth))
    return float(np.mean(scores)) if scores else None


Trained = tuple[Net, list[float], float, int]  # the net, its losses, training seconds, optimiser steps


def _train_objects(
    config: NetConfig, blobs: BlobStore, refs: list[ViewRef], request: TrainRequest, report: Report
) -> Trained:
    samples = []  # only the network-sized inputs and targets are kept, not the decoded views
    for i, (ref, colour, depth) in enumerate(load_images(blobs, refs, config.uses_depth)):
        inputs = object_input(colour, depth, config.scale, config.uses_depth)
        target = object_target(_instance_masks(ref), (ref.height, ref.width), config.scale)
        samples.append(Sample(inputs, target))
        if i % 20 == 0 and not report(0.05 * i / len(refs), f"loaded {i}/{len(refs)} views"):
            raise Cancelled()
    options = TrainOptions(
        epochs=request.epochs,
        steps=request.optimiser_steps,
        batch_size=request.batch_size,
        seed=request.seed,
        device=request.device,
    )
    result = train(config, samples, options, lambda f, m: report(0.05 + 0.9 * f, m))
    return result.net, result.losses, result.seconds, result.steps


def _train_brandnames(
    config: NetConfig, blobs: BlobStore, refs: list[ViewRef], request: TrainRequest, report: Report
) -> Trained:
    """The factored model on views streamed from the blob store (bounded memory at any set size); ``batch_size``
    is the views per step, ``epochs`` (when given) how often each view is seen."""
    source = StreamedBrandViews(blobs, refs, config.classes, config.scale)
    steps = request.optimiser_steps
    if request.epochs is not None:
        steps = steps_for_epochs(len(refs), request.epochs, request.batch_size)
    options = BrandTrainOptions(
        steps=steps, views_per_step=request.batch_size, seed=request.seed, device=request.device
    )
    result = train_brand_model(config, source, options, lambda f, m: report(0.95 * f, m))
    return result.model, result.losses, result.seconds, result.steps


def train_model(
    db: Database,
    blobs: BlobStore,
    request: TrainRequest,
    user_id: int | None,
    report: Report,
    job_id: int | None = None,
) -> dict[str, Any]:
    """Train, score on the held-out views and register a model; returns the job result (model id, metrics)."""
    request.check()
    start = time.perf_counter()
    kinds = (LabelKind.object,) if request.kind is ModelKind.object else (LabelKind.brandname, LabelKind.object)
    with db.read_session() as session:
        dataset = get_dataset(session, request.dataset_id)
        refs = labelled_views(session, dataset.id, kinds)
        slugs = tuple(session.scalars(select(Product.slug).order_by(Product.id)))
        dataset_name = dataset.name
    if not refs:
        raise InvalidInput(
            "dataset_id", f"dataset {dataset_name!r} has no accepted or synthetic {request.kind.value} labels"
        )
    train_refs, held_refs = split_views(refs, request)
    uses_depth = request.kind is ModelKind.object and request.depth and all(r.depth_blob for r in train_refs)
    if request.kind is ModelKind.object:
        config = NetConfig(
            "object",
            3 + DEPTH_CHANNELS if uses_depth else 3,
            OBJECT_MAPS,
            base=OBJECT_BASE,
            scale=OBJECT_SCALE,
            uses_depth=uses_depth,
        )
    else:
        config = NetConfig(
            "brandname", 1, 1, base=BRAND_BASE, levels=BRAND_LEVELS, scale=BRAND_SCALE, classes=slugs,
            classifier_base=BRAND_CLASSIFIER_BASE,
        )  # fmt: skip
    try:
        if config.kind == "brandname":
            net, losses, seconds, steps = _train_brandnames(config, blobs, train_refs, request, report)
        else:
            net, losses, seconds, steps = _train_objects(config, blobs, train_refs, request, report)
    except TrainingCancelled:
        raise Cancelled() from None
    report(0.96, f"scoring on {len(held_refs)} held-out views")
    heldout = _heldout_iou(net, request.kind, list(load_images(blobs, held_refs, uses_depth)))
    metrics = {
        "heldout_iou": heldout,
        "heldout_views": [r.id for r in held_refs],
        "heldout_scenes": sorted({r.scene_id for r in held_refs}),
        "train_views": [r.id for r in train_refs],
        "train_seconds": round(seconds, 2),
        "total_seconds": round(time.perf_counter() - start, 2),
        "steps": steps,
        "final_loss": round(losses[-1], 5),
        "uses_depth": uses_depth,
    }
    trained_on = sorted({label.id for r in train_refs for label in r.labels if label.kind in kinds})
    name = request.name or f"{request.kind.value} on {dataset_name} ({len(train_refs)} views)"
    with db.write_session() as session:
        user = session.get(User, user_id) if user_id is not None else None
        model = register_model(
            session,
            blobs,
            net,
            name,
            dataset_id=request.dataset_id,
            trained_on=trained_on,
            metrics=metrics,
            job_id=job_id,
            user=user,
        )
        model_id = model.id
    log.info("model %d trained on %d views in %.1f s, held-out IoU %s", model_id, len(train_refs), seconds, heldout)
    return {
        "model_id": model_id,
        "heldout_iou": heldout,
        "train_views": len(train_refs),
        "train_seconds": metrics["train_seconds"],
    }
