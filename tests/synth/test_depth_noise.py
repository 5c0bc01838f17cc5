"""The SR300-like depth model on depth images whose answer is known: flat planes, a step, dark and shiny patches."""

from __future__ import annotations

import numpy as np
import pytest

from synth.depth_noise import SR300Noise, depth_edges, sr300_depth

SHAPE = (240, 320)
GREY = np.full((*SHAPE, 3), 128, np.uint8)
NO_HOLES = SR300Noise(edge_drop=0.0, dark_drop=0.0, shiny_drop=0.0, speckle_drop=0.0)


def plane(depth_mm: float) -> np.ndarray:
    return np.full(SHAPE, depth_mm, np.uint16)


def test_the_same_generator_state_gives_the_same_depth() -> None:
    depth = plane(650)
    a = sr300_depth(depth, GREY, np.random.default_rng(4))
    b = sr300_depth(depth, GREY, np.random.default_rng(4))
    c = sr300_depth(depth, GREY, np.random.default_rng(5))
    assert a.dtype == np.uint16 and a.shape == SHAPE
    np.testing.assert_array_equal(a, b)
    assert (a != c).any()


@pytest.mark.parametrize("depth_mm", [400.0, 700.0, 1000.0, 1400.0])
def test_noise_is_unbiased_and_its_spread_grows_with_depth_squared(depth_mm: float) -> None:
    model = NO_HOLES
    noisy = sr300_depth(plane(depth_mm), GREY, np.random.default_rng(0), model).astype(np.float64)
    assert (noisy > 0).all()
    expected = float(model.sigma_at(depth_mm))
    assert abs(noisy.mean() - depth_mm) < 0.1 * expected + 0.05
    # quantisation to whole mm adds 1/12 mm² of variance
    assert noisy.std() == pytest.approx(np.sqrt(expected**2 + 1 / 12), rel=0.1)


def test_the_far_spread_is_many_times_the_near_one() -> None:
    near = sr300_depth(plane(300), GREY, np.random.default_rng(1), NO_HOLES).astype(np.float64)
    far = sr300_depth(plane(1200), GREY, np.random.default_rng(1), NO_HOLES).astype(np.float64)
    assert far.std() > 5 * near.std()


def test_out_of_range_and_missing_depth_give_no_depth() -> None:
    depth = plane(650)
    depth[:, :40] = 0  # nothing there
    depth[:, 40:80] = 150  # nearer than the SR300's 0.2 m
    depth[:, 80:120] = 1800  # beyond its 1.5 m
    noisy = sr300_depth(depth, GREY, np.random.default_rng(2), NO_HOLES)
    assert (noisy[:, :120] == 0).all()
    assert (noisy[:, 130:] > 0).all()


def test_holes_gather_at_depth_edges() -> None:
    depth = plane(700)
    depth[:, 160:] = 600  # a 100 mm step between columns 159 and 160
    model = SR300Noise(dark_drop=0.0, shiny_drop=0.0, speckle_drop=0.0)
    noisy = sr300_depth(depth, GREY, np.random.default_rng(3), model)
    band = depth_edges(depth, model.edge_jump_mm, model.edge_px)
    assert band[:, 158:162].all() and not band[:, :150].any() and not band[:, 170:].any()
    hole = noisy == 0
    assert hole[:, 158:162].mean() == pytest.approx(model.edge_drop, abs=0.1)
    assert not hole[:, :150].any() and not hole[:, 170:].any()


def test_holes_on_dark_and_on_shiny_surfaces() -> None:
    colour = GREY.copy()
    colour[:80] = 5  # nearly black
    colour[160:] = 252  # saturated: a specular highlight
    model = SR300Noise(edge_drop=0.0, speckle_drop=0.0)
    hole = sr300_depth(plane(650), colour, np.random.default_rng(6), model) == 0
    dark_expected = model.dark_drop * (model.dark_level - 5) / model.dark_level
    assert hole[:80].mean() == pytest.approx(dark_expected, abs=0.08)
    assert hole[160:].mean() == pytest.approx(model.shiny_drop, abs=0.08)
    assert not hole[80:160].any()
    without_colour = sr300_depth(plane(650), None, np.random.default_rng(6), model)
    assert (without_colour > 0).all()


def test_speckle_holes_are_rare_and_come_in_blocks() -> None:
    model = SR300Noise(edge_drop=0.0, dark_drop=0.0, shiny_drop=0.0, speckle_drop=0.01, hole_block_px=2)
    hole = sr300_depth(plane(650), GREY, np.random.default_rng(7), model) == 0
    assert 0.005 < hole.mean() < 0.015
    blocks = hole.reshape(SHAPE[0] // 2, 2, SHAPE[1] // 2, 2)
    assert (blocks.all(axis=(1, 3)) == blocks.any(axis=(1, 3))).all()  # a 2 × 2 block is dropped whole or not


def test_a_colour_of_another_size_is_refused() -> None:
    with pytest.raises(ValueError, match="same size"):
        sr300_depth(plane(650), np.zeros((10, 10, 3), np.uint8), np.random.default_rng(0))
