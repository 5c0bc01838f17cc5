"""The benchmark's subsets are the paper's, and the scene selector follows each subset's visible brand names."""

from __future__ import annotations

import numpy as np

from labeling.records import ObjectRecord
from labeling.vocabulary import BrandFacing, Subset
from synth.benchmark import CANDIDATES_PER_SCENE, PAPER_SUBSETS, SceneSelector, candidate_number
from synth.generate import SceneRecord


def test_the_subsets_are_the_papers() -> None:
    assert [(p.subset, p.scenes, p.objects) for p in PAPER_SUBSETS] == [
        (Subset.single_1, 50, 1),
        (Subset.duplicated_2, 90, 2),
        (Subset.multiple_2, 90, 2),
        (Subset.clutter_3, 20, 3),
        (Subset.clutter_5, 20, 5),
        (Subset.clutter_7, 20, 7),
    ]
    assert sum(p.scenes for p in PAPER_SUBSETS) == 290 and sum(p.paper_objects for p in PAPER_SUBSETS) == 710
    assert sum(p.paper_visible_brandnames for p in PAPER_SUBSETS) == 476
    assert all(p.brand_down == 0 for p in PAPER_SUBSETS[:3]) and all(p.brand_down > 0 for p in PAPER_SUBSETS[3:])
    assert [p.one_product for p in PAPER_SUBSETS] == [False, True, False, False, False, False]
    scaled = [p.scaled(0.1) for p in PAPER_SUBSETS]
    assert [(p.scenes, p.paper_visible_brandnames) for p in scaled] == [
        (5, 5),
        (9, 14),
        (9, 16),
        (2, 3),
        (2, 3),
        (2, 6),
    ]


def test_candidates_of_different_subsets_never_share_a_scene() -> None:
    numbers = {candidate_number(p, k) for p in PAPER_SUBSETS for k in range((CANDIDATES_PER_SCENE + 1) * p.scenes)}
    assert len(numbers) == sum((CANDIDATES_PER_SCENE + 1) * p.scenes for p in PAPER_SUBSETS)


def test_the_selector_lands_on_the_target_from_candidates_that_would_miss_it() -> None:
    rng = np.random.default_rng(4)
    for scenes, target, objects in ((20, 59, 7), (90, 145, 2), (50, 50, 1), (20, 32, 5)):
        selector = SceneSelector(scenes, target)
        taken = []
        while not selector.done:
            count = int(rng.binomial(objects, 0.35))  # about 0.35 × objects per scene: far from most targets
            if selector.offer(count):
                taken.append(count)
        assert len(taken) == scenes
        assert abs(sum(taken) - target) <= max(1, 0.5 * target / scenes), (scenes, target, sum(taken))
        assert selector.offered <= CANDIDATES_PER_SCENE * scenes


def test_the_selector_takes_whatever_comes_once_its_candidates_run_out() -> None:
    selector = SceneSelector(3, 30)  # 10 visible brand names a scene: never offered
    for _ in range(CANDIDATES_PER_SCENE * 3):
        assert not selector.offer(0)
    assert selector.offer(0) and selector.offer(0) and selector.offer(0) and selector.done


def test_a_candidate_whose_object_toppled_brand_down_is_no_brand_up_scene() -> None:
    eye = np.eye(4).tolist()
    up = ObjectRecord("a", 1, eye, BrandFacing.up)
    down = ObjectRecord("b", 2, eye, BrandFacing.down)
    single, clutter = PAPER_SUBSETS[2], PAPER_SUBSETS[3]
    assert single.admits(SceneRecord(0, "s", 0, (up, up), ())) and not single.admits(
        SceneRecord(0, "s", 0, (up, down), ())
    )
    assert clutter.admits(SceneRecord(0, "s", 0, (up, down), ()))
