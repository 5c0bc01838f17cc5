"""The rotation-variant brand-name segmenter's 4-rotation inference, on a toy net that learnt upright bars only."""

from __future__ import annotations

import numpy as np
import pytest

from labeling.masks import iou
from labeling.prelabel.brandnames import (
    BrandMask,
    class_map,
    reading_from_rotation,
    rotation_predictions,
    segment_brandnames,
)
from labeling.prelabel.inputs import class_target, gray_input
from labeling.prelabel.nets import NetConfig, UNet
from labeling.prelabel.training import Sample, TrainingCancelled, TrainOptions, train

H, W = 96, 128
CONFIG = NetConfig("brandname", 1, 2, base=8, levels=3, scale=1.0, classes=("bar",))


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, list[tuple[int, np.ndarray]]]:
    """White image with a black 44 × 10 bar lying (the positive, like upright text) and one standing (negative)."""
    image = np.full((H, W, 3), 235, np.uint8)
    lying = np.zeros((H, W), bool)
    x, y = int(rng.integers(4, W // 2 - 44)), int(rng.integers(4, H - 14))
    lying[y : y + 10, x : x + 44] = True
    standing = np.zeros((H, W), bool)
    x, y = int(rng.integers(W // 2 + 4, W - 14)), int(rng.integers(4, H - 48))
    standing[y : y + 44, x : x + 10] = True
    image[lying | standing] = 20
    return image, [(1, lying)]


@pytest.fixture(scope="module")
def bar_net() -> UNet:
    rng = np.random.default_rng(0)
    samples = []
    for _ in range(24):
        image, masks = _scene(rng)
        samples.append(Sample(gray_input(image, 1.0), class_target(masks, 1, (H, W), 1.0)))
    return train(CONFIG, samples, TrainOptions(steps=150, batch_size=8, learning_rate=1e-2)).net


def _test_image() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    image = np.full((H, W, 3), 235, np.uint8)
    lying = np.zeros((H, W), bool)
    lying[20:30, 10:54] = True
    standing = np.zeros((H, W), bool)
    standing[30:74, 90:100] = True
    image[lying | standing] = 20
    return image, lying, standing


def _matched(masks: list[BrandMask], truth: np.ndarray) -> BrandMask:
    best = max(masks, key=lambda m: iou(m.mask, truth))
    assert iou(best.mask, truth) > 0.6
    return best


def test_one_rotation_sees_only_the_upright_bar(bar_net: UNet) -> None:
    image, lying, standing = _test_image()
    unrotated = rotation_predictions(bar_net, image)[0]
    fg = unrotated.argmax(axis=0) == 1
    assert iou(fg, lying) > 0.6
    assert (fg & standing).sum() < 0.2 * standing.sum()  # rotation-variant: a standing bar is background


def test_four_rotations_find_both_bars_with_their_angles(bar_net: UNet) -> None:
    image, lying, standing = _test_image()
    masks = segment_brandnames(bar_net, image)
    assert len(masks) == 2
    assert abs(_matched(masks, lying).rect.angle_deg) < 5
    assert abs(abs(_matched(masks, standing).rect.angle_deg) - 90) < 5
    classes = class_map(masks, (H, W), {"bar": 7})
    assert set(np.unique(classes)) == {0, 7} and classes[lying].mean() > 6


def test_a_view_rotated_by_90_degrees_gives_the_same_masks_rotated(bar_net: UNet) -> None:
    image, _, _ = _test_image()
    masks = segment_brandnames(bar_net, image)
    rotated = segment_brandnames(bar_net, np.ascontiguousarray(np.rot90(image)))
    assert len(masks) == len(rotated) == 2
    expected = sorted(np.rot90(m.mask).tobytes() for m in masks)
    assert sorted(m.mask.tobytes() for m in rotated) == expected


def test_training_stops_when_progress_asks() -> None:
    rng = np.random.default_rng(1)
    image, masks = _scene(rng)
    sample = Sample(gray_input(image, 1.0), class_target(masks, 1, (H, W), 1.0))
    seen: list[float] = []

    def progress(fraction: float, _: str) -> bool:
        seen.append(fraction)
        return len(seen) < 2

    with pytest.raises(TrainingCancelled):
        train(CONFIG, [sample], TrainOptions(epochs=10), progress)
    assert len(seen) == 2


@pytest.mark.parametrize(
    ("long_side", "k", "reading"),
    [
        (10.0, 0, 10.0),  # found upright: reads along its long side
        (-80.0, 1, -80.0),  # turned 90° counter-clockwise it read at 10°: in the view it reads downwards
        (-80.0, 3, 100.0),  # turned 270° it read at 10°: in the view it reads up and to the left
        (5.0, 2, -175.0),  # found upside down: reads right to left in the view
        (44.0, 0, 44.0),
        (-46.0, 1, -46.0),  # near ±45° a brand name shows in two rotations; each gives the same line
    ],
)
def test_the_rotation_a_brand_name_fired_in_gives_its_reading_direction(
    long_side: float, k: int, reading: float
) -> None:
    assert reading_from_rotation(long_side, k) == pytest.approx(reading)


def test_segmented_bars_carry_a_reading_along_their_long_side(bar_net: UNet) -> None:
    image, lying, standing = _test_image()
    masks = segment_brandnames(bar_net, image)
    for m in masks:
        assert abs((m.reading_deg - m.rect.angle_deg + 90) % 180 - 90) < 1e-6  # along the long side
        assert m.reading_deg == pytest.approx(reading_from_rotation(m.rect.angle_deg, m.rotation))
    assert _matched(masks, standing).rotation in (1, 3) and _matched(masks, lying).rotation in (0, 2)
