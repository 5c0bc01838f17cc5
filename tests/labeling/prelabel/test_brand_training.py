"""The factored brand-name model: rotated windows that keep it rotation-variant, upright patches, deterministic
batches from any source, and a tiny model that learns words and their products."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from labeling.masks import iou, polygon_mask
from labeling.prelabel.brand_crops import BrandInstance, BrandView, LabelledBrand, brand_view, upright, window
from labeling.prelabel.brand_training import BrandTrainOptions, batches, train_brand_model
from labeling.prelabel.brandnames import segment_brandnames
from labeling.prelabel.nets import BrandModel, NetConfig

H, W = 96, 128
COLOURS = {0: (200, 60, 50), 1: (50, 90, 200)}  # the two toy products: a word on a red or on a blue face
CONFIG = NetConfig("brandname", 1, 1, base=6, levels=3, scale=1.0, classes=("red", "blue"), classifier_base=6)


def _word(cls: int) -> np.ndarray:
    """A 40 × 14 px face with a dark word on it, reading left to right."""
    face = np.zeros((14, 40, 3), np.uint8)
    face[:] = COLOURS[cls]
    cv2.putText(face, "Abc", (2, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (15, 15, 20), 1, cv2.LINE_AA)
    return face


def _view(words: list[tuple[int, int, int, int]], seed: int = 0) -> tuple[np.ndarray, list[LabelledBrand]]:
    """A gray view holding ``(cls, turns, x, y)`` words: turned ``turns`` × 90° counter-clockwise, top-left at
    (x, y); the labels are the words' rectangles with their reading directions."""
    rng = np.random.default_rng(seed)
    image = np.full((H, W, 3), 150, np.uint8) + rng.integers(0, 20, (H, W, 1)).astype(np.uint8)
    labels = []
    for cls, turns, x, y in words:
        face = np.rot90(_word(cls), turns)
        h, w = face.shape[:2]
        image[y : y + h, x : x + w] = face
        corners = [[x, y], [x + w, y], [x + w, y + h], [x, y + h]]
        labels.append(LabelledBrand(cls, [corners], float(((90 * turns + 180) % 360) - 180), True))
    return image, labels


def test_a_window_is_foreground_only_in_the_turns_that_read_upright() -> None:
    rng = np.random.default_rng(0)
    for reading, turns in ((0.0, {0}), (180.0, {2}), (90.0, {3}), (-45.0, {0, 1}), (44.0, {0}), (46.0, {3})):
        view = BrandView(
            np.zeros((H, W), np.uint8),
            np.pad(np.ones((20, 40), np.uint8), ((30, H - 50), (40, W - 80))),
            (BrandInstance(0, reading, True),),
            (np.zeros((1, 32, 96, 3), np.uint8),),
        )
        seen = {k for k in range(4) if window(view, k, rng, size=H)[1].any()}
        assert seen == turns, reading
        assert all(upright(reading, k) == (k in turns) for k in range(4))


def test_a_brand_name_read_back_upright_whatever_its_turn() -> None:
    image, labels = _view([(0, 0, 40, 40)])
    flat = brand_view(image, labels, 1.0, seed=1).patches[0][0].astype(float)
    for turns in (1, 2, 3):
        turned = np.ascontiguousarray(np.rot90(image, turns))
        h, w = image.shape[:2]
        # the word's rectangle turned with the view: (x, y) → (y, w - x) per turn counter-clockwise
        corners = np.asarray(labels[0].parts[0], float)
        for _ in range(turns):
            corners = np.stack([corners[:, 1], (w if _ % 2 == 0 else h) - corners[:, 0]], axis=1)
        label = LabelledBrand(0, [corners.tolist()], float(((90 * turns + 180) % 360) - 180), True)
        patch = brand_view(turned, [label], 1.0, seed=1).patches[0][0].astype(float)
        ink, word = patch.mean(axis=2) < 90, flat.mean(axis=2) < 90  # the dark letters
        same, upside_down = iou(ink, word), iou(ink, np.rot90(word, 2))
        assert same > 0.45 and upside_down < same - 0.25, (turns, same, upside_down)  # the same word, upright


class Decoding:
    """A streamed source: each view built from its encoded PNG when asked for, as the blob-store source does."""

    def __init__(self, encoded: list[tuple[bytes, list[LabelledBrand]]]) -> None:
        self.encoded = encoded
        self.calls = 0

    def __len__(self) -> int:
        return len(self.encoded)

    def __getitem__(self, index: int) -> BrandView:
        self.calls += 1
        png, labels = self.encoded[index]
        bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        assert bgr is not None
        return brand_view(np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), np.uint8), labels, 1.0, seed=index)


def _toy_set(count: int, seed: int) -> list[tuple[np.ndarray, list[LabelledBrand]]]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(count):
        cls, turns = int(rng.integers(2)), int(rng.integers(4))
        span = (40, 14) if turns % 2 == 0 else (14, 40)
        x, y = int(rng.integers(2, W - span[0] - 2)), int(rng.integers(2, H - span[1] - 2))
        out.append(_view([(cls, turns, x, y)], seed=i))
    return out


def test_streamed_and_in_memory_sources_give_the_same_batches() -> None:
    toy = _toy_set(10, 3)
    memory = [brand_view(image, labels, 1.0, seed=i) for i, (image, labels) in enumerate(toy)]
    streamed = Decoding(
        [(cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))[1].tobytes(), labels) for image, labels in toy]
    )
    options = BrandTrainOptions(steps=6, views_per_step=4, window_px=64, seed=5)
    for a, b in zip(batches(memory, options), batches(streamed, options), strict=True):
        assert np.array_equal(a.windows, b.windows) and np.array_equal(a.targets, b.targets)
        assert np.array_equal(a.patches, b.patches) and np.array_equal(a.classes, b.classes)
    assert streamed.calls == 6 * 4  # decoded on demand: once per use, nothing kept
    other = next(iter(batches(memory, BrandTrainOptions(steps=1, views_per_step=4, window_px=64, seed=6))))
    first = next(iter(batches(memory, options)))
    assert not np.array_equal(other.windows, first.windows)  # the seed decides


def test_a_tiny_model_learns_upright_words_and_names_their_product() -> None:
    toy = _toy_set(40, 7)
    source = [brand_view(image, labels, 1.0, seed=i) for i, (image, labels) in enumerate(toy)]
    options = BrandTrainOptions(steps=250, views_per_step=8, window_px=64, learning_rate=1e-2, prefetch=0)
    result = train_brand_model(CONFIG, source, options)
    assert isinstance(result.model, BrandModel) and result.losses[-1] < 0.5 * result.losses[0]
    image, labels = _view([(0, 0, 10, 10), (1, 1, 90, 40)], seed=99)  # a red word reading 0°, a blue one at 90°
    found = segment_brandnames(result.model, image)
    assert len(found) == 2
    for label in labels:
        truth = polygon_mask(label.parts, W, H)
        best = max(found, key=lambda m: iou(m.mask, truth))
        assert iou(best.mask, truth) > 0.5
        assert best.product == CONFIG.classes[label.cls]
        assert abs(((best.reading_deg - label.reading_deg + 180) % 360) - 180) < 15


def test_training_refuses_what_it_cannot_train() -> None:
    with pytest.raises(ValueError, match="source"):
        train_brand_model(CONFIG, [], BrandTrainOptions(steps=1))
    with pytest.raises(ValueError, match="classifier_base"):
        train_brand_model(
            NetConfig("brandname", 1, 2, base=4, levels=2, classes=("a",)), _toy_views(), BrandTrainOptions(steps=1)
        )


def _toy_views() -> list[BrandView]:
    return [brand_view(image, labels, 1.0, seed=i) for i, (image, labels) in enumerate(_toy_set(2, 1))]
