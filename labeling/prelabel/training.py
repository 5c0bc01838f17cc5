"""Training a pre-labeller net from scratch on a handful of labelled views.

Object nets learn a soft per-pixel coverage (and, with a second map, the instances' boundary bands) with BCE +
soft Dice per map; brand-name nets learn class probabilities with cross-entropy + Dice on the brand pixels. Object
samples get dihedral flips and photometric jitter; brand-name samples only photometric jitter, because the net
must stay rotation-variant (it fires on upright text only).
Computation runs under bf16 autocast on CPUs that have it (AMX), where it is about twice as fast as fp32.
"""

from __future__ import annotations

import logging
import math
import time
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from labeling.prelabel.inputs import Array
from labeling.prelabel.nets import NetConfig, UNet, build

log = logging.getLogger(__name__)

Progress = Callable[[float, str], bool]


class TrainingCancelled(Exception):
    """Raised when the progress callback asks to stop."""


@dataclass(frozen=True)
class Sample:
    """Network input ``(C, h, w)`` and target ``(K, h, w)``: coverage (object) or class probabilities (brand)."""

    inputs: Array
    target: Array


@dataclass(frozen=True)
class TrainOptions:
    """``epochs`` when given, else as many epochs as make about ``steps`` optimiser steps."""

    epochs: int | None = None
    steps: int = 500
    batch_size: int = 8
    learning_rate: float = 3e-3
    seed: int = 0
    bf16: bool = True
    device: str = "cpu"  # a torch device, e.g. cuda; the trained net comes back on the CPU


@dataclass(frozen=True)
class TrainResult:
    net: UNet
    losses: list[float]
    seconds: float
    steps: int


def bf16_available() -> bool:
    """Whether this CPU runs bf16 matrix work natively (AMX or AVX-512 BF16)."""
    try:
        flags = open("/proc/cpuinfo").read()  # noqa: PTH123, SIM115 - Linux only, absent elsewhere
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


def _batches(samples: Sequence[Sample], batch_size: int, rng: np.random.Generator) -> list[list[int]]:
    by_shape: dict[tuple[int, ...], list[int]] = defaultdict(list)
    for i, s in enumerate(samples):
        by_shape[s.inputs.shape].append(i)
    batches: list[list[int]] = []
    for indices in by_shape.values():
        order = rng.permutation(indices).tolist()
        batches.extend(order[i : i + batch_size] for i in range(0, len(order), batch_size))
    rng.shuffle(batches)
    return batches


def _augment(x: Tensor, y: Tensor, kind: str, rng: np.random.Generator) -> tuple[Tensor, Tensor]:
    n = x.shape[0]
    gain = torch.from_numpy(rng.uniform(0.7, 1.3, (n, 1, 1, 1)).astype(np.float32))
    bias = torch.from_numpy(rng.uniform(-0.4, 0.4, (n, 1, 1, 1)).astype(np.float32))
    x = x.clone()
    colour = slice(0, 3) if kind == "object" else slice(0, 1)
    x[:, colour] = x[:, colour] * gain + bias
    if kind == "object":
        x[:, colour] *= torch.from_numpy(rng.uniform(0.85, 1.15, (n, 3, 1, 1)).astype(np.float32))
        if rng.random() < 0.5:
            x, y = x.flip(-1), y.flip(-1)
        if rng.random() < 0.5:
            x, y = x.flip(-2), y.flip(-2)
    return x, y


def _loss(logits: Tensor, target: Tensor, kind: str) -> Tensor:
    if kind == "object":
        prob = torch.sigmoid(logits)  # per map: objects, and the boundary bands where the net has that map
        bce = F.binary_cross_entropy_with_logits(logits, target)
        inter = (prob * target).sum(dim=(2, 3))
        dice = 1 - (2 * inter + 1) / (prob.sum(dim=(2, 3)) + target.sum(dim=(2, 3)) + 1)
        return bce + dice.mean()
    ce = -(target * F.log_softmax(logits, dim=1)).sum(dim=1).mean()
    fg_prob = 1 - torch.softmax(logits, dim=1)[:, 0]
    fg = 1 - target[:, 0]
    inter = (fg_prob * fg).sum(dim=(1, 2))
    dice = 1 - (2 * inter + 1) / (fg_prob.sum(dim=(1, 2)) + fg.sum(dim=(1, 2)) + 1)
    return ce + dice.mean()


def train(
    config: NetConfig, samples: Sequence[Sample], options: TrainOptions, progress: Progress | None = None
) -> TrainResult:
    """Train a new net of ``config`` on ``samples``; ``progress(fraction, message)`` returning False cancels."""
    if not samples:
        raise ValueError("samples: nothing to train on")
    for i, s in enumerate(samples):
        if s.inputs.shape[0] != config.in_channels or s.target.shape[0] != max(config.out_channels, 1):
            raise ValueError(f"samples[{i}]: channels {s.inputs.shape[0]}/{s.target.shape[0]} do not fit the net")
    start = time.perf_counter()
    torch.manual_seed(options.seed)
    rng = np.random.default_rng(options.seed)
    net = build(config)
    if not isinstance(net, UNet):
        raise ValueError("config: a factored brand-name model trains with labeling.prelabel.brand_training")
    device = torch.device(options.device)
    net.to(device).train()
    per_epoch = math.ceil(len(samples) / options.batch_size)
    epochs = options.epochs or max(1, math.ceil(options.steps / per_epoch))
    total = epochs * per_epoch
    optimiser = torch.optim.AdamW(net.parameters(), lr=options.learning_rate, weight_decay=1e-4)
    schedule = torch.optim.lr_scheduler.OneCycleLR(
        optimiser, max_lr=options.learning_rate, total_steps=total, pct_start=0.15
    )
    use_bf16 = options.bf16 and (bf16_available() if device.type == "cpu" else True)
    losses: list[float] = []
    step = 0
    for epoch in range(epochs):
        epoch_loss = 0.0
        for batch in _batches(samples, options.batch_size, rng):
            x = torch.from_numpy(np.stack([samples[i].inputs for i in batch]))
            y = torch.from_numpy(np.stack([samples[i].target for i in batch]))
            x, y = _augment(x, y, config.kind, rng)
            x, y = x.to(device), y.to(device)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=use_bf16):
                logits = net(x)
            loss = _loss(logits.float(), y, config.kind)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()  # type: ignore[no-untyped-call]
            optimiser.step()
            schedule.step()
            step += 1
            epoch_loss += float(loss.detach()) * len(batch)
        losses.append(epoch_loss / len(samples))
        message = f"epoch {epoch + 1}/{epochs}, loss {losses[-1]:.4f}"
        log.debug(message)
        if progress is not None and not progress((epoch + 1) / epochs, message):
            raise TrainingCancelled(message)
    net.to("cpu").eval()
    return TrainResult(net, losses, time.perf_counter() - start, step)
