"""A compact U-Net: ``levels`` stride-2 poolings, ``base`` channels doubling per level, logits out.

Used for both pre-labellers: the object FCN (colour + depth channels, one logit: object vs background) and the
brand-name FCN (grayscale, one map per product plus background). Inputs of any size are padded to a multiple of
``2**levels`` and the logits cropped back, so the net is fully convolutional.
"""

from __future__ import annotations

import copy
import weakref
from dataclasses import asdict, dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn


@dataclass(frozen=True)
class NetConfig:
    """Architecture and input contract of a pre-labeller network.

    ``kind`` is ``object`` or ``brandname``; ``scale`` is the factor from view pixels to network pixels
    (0.25: a 640 × 480 view is seen at 160 × 120); ``classes`` names the brand-name net's products: the output
    maps after the first (background) one, or with ``classifier_base`` > 0 the classes of the factored model's
    patch classifier (:class:`BrandModel`, whose segmenter has one output map).
    """

    kind: str
    in_channels: int
    out_channels: int
    base: int = 16
    levels: int = 4
    scale: float = 0.25
    uses_depth: bool = False
    classes: tuple[str, ...] = ()
    classifier_base: int = 0

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["classes"] = list(self.classes)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NetConfig:
        fields = dict(data)
        fields["classes"] = tuple(fields.get("classes", ()))
        return cls(**fields)


def _block(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class UNet(nn.Module):
    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        self.config = config
        widths = [config.base * 2**i for i in range(config.levels + 1)]
        self.down = nn.ModuleList([_block(config.in_channels, widths[0])])
        self.down.extend(_block(widths[i], widths[i + 1]) for i in range(config.levels))
        self.up = nn.ModuleList(
            nn.ConvTranspose2d(widths[i + 1], widths[i], 2, stride=2) for i in reversed(range(config.levels))
        )
        self.merge = nn.ModuleList(_block(2 * widths[i], widths[i]) for i in reversed(range(config.levels)))
        self.head = nn.Conv2d(widths[0], config.out_channels, 1)

    def forward(self, x: Tensor) -> Tensor:
        height, width = x.shape[-2:]
        step = 2**self.config.levels
        x = F.pad(x, (0, -width % step, 0, -height % step))
        skips = []
        for i, block in enumerate(self.down):
            x = block(x if i == 0 else F.max_pool2d(x, 2))
            skips.append(x)
        skips.pop()
        for up, merge in zip(self.up, self.merge, strict=True):
            x = merge(torch.cat([up(x), skips.pop()], dim=1))
        out: Tensor = self.head(x)
        return out[..., :height, :width]


class PatchClassifier(nn.Module):
    """Product logits ``(N, K)`` of upright brand-name patches ``(N, 3, h, w)`` (RGB scaled to [-1, 1]): three
    stages of two convolutions and a pooling, ``base``, 2 ``base`` and 4 ``base`` channels, global average."""

    def __init__(self, classes: int, base: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        cin = 3
        for width in (base, 2 * base, 4 * base):
            layers += [*_block(cin, width), nn.MaxPool2d(2)]
            cin = width
        self.features = nn.Sequential(*layers)
        self.head = nn.Linear(cin, classes)

    def forward(self, x: Tensor) -> Tensor:
        out: Tensor = self.head(self.features(x).mean(dim=(2, 3)))
        return out


class BrandModel(nn.Module):
    """The factored brand-name model (:mod:`labeling.prelabel.brand_crops`): ``segmenter``, a :class:`UNet` of one
    logit per pixel (a brand name reading within ±45° of the horizontal, or not) on grayscale at
    ``config.scale``, and ``classifier``, a :class:`PatchClassifier` naming ``config.classes``.

    Instead of one map per product learnt from scratch, the segmenter's question is the same for every product
    and the classifier sees small upright patches: both are cheap to learn on a CPU.
    """

    def __init__(self, config: NetConfig) -> None:
        super().__init__()
        self.config = config
        self.segmenter = UNet(config)
        self.classifier = PatchClassifier(len(config.classes), config.classifier_base)

    def forward(self, x: Tensor) -> Tensor:
        """The segmenter's logits ``(N, 1, h, w)``."""
        out: Tensor = self.segmenter(x)
        return out


Net = UNet | BrandModel


def build(config: NetConfig) -> Net:
    """The net ``config`` describes: a :class:`BrandModel` for a brand-name config with ``classifier_base``, else a
    :class:`UNet`."""
    if config.kind not in ("object", "brandname"):
        raise ValueError(f"kind: must be object or brandname, got {config.kind!r}")
    if config.in_channels < 1 or config.out_channels < 1 or config.base < 1 or not 1 <= config.levels <= 6:
        raise ValueError("channels, base and levels (1–6) must be positive")
    if config.classifier_base:
        if config.kind != "brandname" or config.out_channels != 1 or not config.classes:
            raise ValueError("classifier_base: only a brand-name net of one output map and named classes has one")
        return BrandModel(config)
    return UNet(config)


_inference: weakref.WeakKeyDictionary[nn.Module, nn.Module] = weakref.WeakKeyDictionary()


def for_inference(net: nn.Module) -> nn.Module:
    """The net in eval mode with each BatchNorm folded into its convolution (about 2× faster on the CPU).

    Cached per net; a net that cannot be traced is returned unfused.
    """
    if net not in _inference:
        from torch.fx.experimental.optimization import fuse

        net.eval()
        try:
            fused: nn.Module = fuse(copy.deepcopy(net))
        except Exception:  # tracing is an optimisation only
            fused = net
        _inference[net] = fused.eval()
    return _inference[net]
