"""Training the factored brand-name model (:class:`~labeling.prelabel.nets.BrandModel`) from a stream of views.

Each step draws ``views_per_step`` views from a shuffled pass over the source, cuts ``windows_per_view`` windows
from each, every window from the view turned by a random multiple of 90° (so each brand name is foreground in the
turn that brings it upright and background in the others: the segmenter stays rotation-variant), and takes one
patch per brand name of those views for the classifier. The source is indexed, so a streamed one (views decoded
from the blob store as they are needed) and an in-memory one give the same batches for the same seed: only the
source's ``__getitem__`` differs. Memory is bounded by the views of one prefetch window, whatever the set's size.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
import torch.nn.functional as F
from numpy.typing import NDArray
from torch import Tensor

from labeling.prelabel.brand_crops import WINDOW_PX, BrandView, window
from labeling.prelabel.nets import BrandModel, NetConfig, build
from labeling.prelabel.training import TrainingCancelled, bf16_available

log = logging.getLogger(__name__)
Progress = Callable[[float, str], bool]


class ViewSource(Protocol):
    """Training views by index (``0 .. len - 1``); the same index always gives the same view."""

    def __len__(self) -> int: ...

    def __getitem__(self, index: int) -> BrandView: ...


@dataclass(frozen=True)
class BrandTrainOptions:
    steps: int = 1500
    views_per_step: int = 8
    windows_per_view: int = 2
    window_px: int = WINDOW_PX
    learning_rate: float = 3e-3
    seed: int = 0
    bf16: bool = True
    prefetch: int = 2  # decoding threads of a streamed source
    device: str = "cpu"  # a torch device, e.g. cuda; the trained model comes back on the CPU


@dataclass(frozen=True)
class Batch:
    """One step's inputs: windows ``(N, 1, S, S)`` gray ``uint8`` and targets ``(N, 1, S, S)`` ``uint8``; patches
    ``(M, h, w, 3)`` ``uint8`` and their classes ``(M,)``."""

    windows: NDArray[np.uint8]
    targets: NDArray[np.uint8]
    patches: NDArray[np.uint8]
    classes: NDArray[np.int64]


def _view_order(count: int, steps: int, per_step: int, rng: np.random.Generator) -> list[list[int]]:
    """The views of each step: consecutive shuffled passes over the source."""
    needed = steps * per_step
    order: list[int] = []
    while len(order) < needed:
        order.extend(rng.permutation(count).tolist())
    return [order[i * per_step : (i + 1) * per_step] for i in range(steps)]


def _loaded(source: ViewSource, plan: list[list[int]], threads: int) -> Iterator[list[BrandView]]:
    """The views of each step, decoded ``threads`` steps ahead."""
    if threads <= 0:
        for indices in plan:
            yield [source[i] for i in indices]
        return
    with ThreadPoolExecutor(max_workers=threads) as pool:
        pending: list[Future[list[BrandView]]] = []
        ahead = iter(plan)
        for indices in ahead:
            pending.append(pool.submit(lambda ix: [source[i] for i in ix], indices))
            if len(pending) > threads:
                yield pending.pop(0).result()
        while pending:
            yield pending.pop(0).result()


def batches(source: ViewSource, options: BrandTrainOptions) -> Iterator[Batch]:
    """The training batches, deterministic in ``options.seed`` and the source's views."""
    rng = np.random.default_rng(options.seed)
    plan = _view_order(len(source), options.steps, options.views_per_step, rng)
    for views in _loaded(source, plan, options.prefetch):
        windows, targets, patches, classes = [], [], [], []
        for view in views:
            for _ in range(options.windows_per_view):
                gray, target = window(view, int(rng.integers(4)), rng, options.window_px)
                windows.append(gray)
                targets.append(target)
            for instance, choices in zip(view.instances, view.patches, strict=True):
                patches.append(choices[int(rng.integers(len(choices)))])
                classes.append(instance.cls)
        yield Batch(
            np.stack(windows)[:, None],
            np.stack(targets)[:, None],
            np.stack(patches) if patches else np.zeros((0, 1, 1, 3), np.uint8),
            np.asarray(classes, np.int64),
        )


def gray_tensor(gray: NDArray[np.uint8]) -> Tensor:
    """``uint8`` grayscale (any leading shape) normalised as the segmenter reads it (as ``gray_input``)."""
    return (torch.from_numpy(np.ascontiguousarray(gray)).float() / 255.0 - 0.5) / 0.25


def patch_tensor(patches: NDArray[np.uint8]) -> Tensor:
    """``uint8`` ``(N, h, w, 3)`` patches as the classifier reads them: ``(N, 3, h, w)`` in [-1, 1]."""
    return torch.from_numpy(np.ascontiguousarray(patches)).permute(0, 3, 1, 2).float() / 127.5 - 1.0


def _jitter(x: Tensor, rng: np.random.Generator, spread: float) -> Tensor:
    n = x.shape[0]
    gain = torch.from_numpy(rng.uniform(1 - spread, 1 + spread, (n, 1, 1, 1)).astype(np.float32))
    bias = torch.from_numpy(rng.uniform(-spread, spread, (n, 1, 1, 1)).astype(np.float32))
    return x * gain + bias


def _segmenter_loss(logits: Tensor, target: Tensor) -> Tensor:
    prob = torch.sigmoid(logits)
    bce = F.binary_cross_entropy_with_logits(logits, target)
    inter = (prob * target).sum(dim=(1, 2, 3))
    dice = 1 - (2 * inter + 1) / (prob.sum(dim=(1, 2, 3)) + target.sum(dim=(1, 2, 3)) + 1)
    return bce + dice.mean()


@dataclass(frozen=True)
class BrandTrainResult:
    model: BrandModel
    losses: list[float]
    seconds: float
    steps: int


def train_brand_model(
    config: NetConfig, source: ViewSource, options: BrandTrainOptions, progress: Progress | None = None
) -> BrandTrainResult:
    """Train a new factored model of ``config`` on ``source``; ``progress(fraction, message)`` returning False
    cancels (:class:`TrainingCancelled`)."""
    if len(source) == 0:
        raise ValueError("source: no views to train on")
    if options.steps < 1:
        raise ValueError("steps: must be at least 1")
    start = time.perf_counter()
    torch.manual_seed(options.seed)
    model = build(config)
    if not isinstance(model, BrandModel):
        raise ValueError("config: not a factored brand-name model (classifier_base is 0)")
    device = torch.device(options.device)
    model.to(device).train()
    optimiser = torch.optim.AdamW(model.parameters(), lr=options.learning_rate, weight_decay=1e-4)
    schedule = torch.optim.lr_scheduler.OneCycleLR(
        optimiser, max_lr=options.learning_rate, total_steps=options.steps, pct_start=0.15
    )
    use_bf16 = options.bf16 and (bf16_available() if device.type == "cpu" else True)
    augment = np.random.default_rng(options.seed + 1)
    losses: list[float] = []
    running = 0.0
    report_every = max(1, options.steps // 100)
    for step, batch in enumerate(batches(source, options), start=1):
        x = _jitter(gray_tensor(batch.windows), augment, 0.3).to(device)
        y = torch.from_numpy(batch.targets).float().to(device)
        patches = _jitter(patch_tensor(batch.patches), augment, 0.15).to(device) if len(batch.classes) else None
        with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_bf16):
            seg_logits = model.segmenter(x)
            cls_logits = model.classifier(patches) if patches is not None else None
        loss = _segmenter_loss(seg_logits.float(), y)
        if cls_logits is not None:
            loss = loss + F.cross_entropy(cls_logits.float(), torch.from_numpy(batch.classes).to(device))
        optimiser.zero_grad(set_to_none=True)
        loss.backward()  # type: ignore[no-untyped-call]
        optimiser.step()
        schedule.step()
        running += float(loss.detach())
        if step % report_every == 0 or step == options.steps:
            losses.append(running / (report_every if step % report_every == 0 else step % report_every))
            running = 0.0
            message = f"step {step}/{options.steps}, loss {losses[-1]:.4f}"
            log.debug(message)
            if progress is not None and not progress(step / options.steps, message):
                raise TrainingCancelled(message)
    model.to("cpu").eval()
    return BrandTrainResult(model, losses, time.perf_counter() - start, options.steps)


def steps_for_epochs(views: int, epochs: int, views_per_step: int) -> int:
    """Optimiser steps that visit every view ``epochs`` times."""
    return max(1, math.ceil(views * epochs / views_per_step))
