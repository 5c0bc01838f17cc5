from __future__ import annotations

import pytest

from labeling.splits import SplitError, kfold_by_scene, parse_ratios, split_by_scene


def test_ratio_split_is_by_scene_seeded_and_complete() -> None:
    ratios = parse_ratios("train=0.8,val=0.1,test=0.1")
    a = split_by_scene(range(100), ratios, seed=3)
    assert [len(a[k]) for k in ("train", "val", "test")] == [80, 10, 10]
    assert set().union(*a.values()) == set(range(100))
    assert split_by_scene(range(100), ratios, seed=3) == a
    assert split_by_scene(range(100), ratios, seed=4) != a


def test_kfold_validation_folds_partition_the_scenes() -> None:
    folds = kfold_by_scene(range(23), 5, seed=0)
    vals = [folds[f"fold{i}_val"] for i in range(5)]
    assert set().union(*vals) == set(range(23)) and sum(len(v) for v in vals) == 23
    assert all(not (folds[f"fold{i}_train"] & vals[i]) for i in range(5))


@pytest.mark.parametrize("text", ["train=0.5,val=0.4", "train=x", "train", "train=1.2,val=-0.2"])
def test_bad_ratios(text: str) -> None:
    with pytest.raises(SplitError, match="split"):
        parse_ratios(text)


def test_bad_k() -> None:
    with pytest.raises(SplitError, match="kfold"):
        kfold_by_scene(range(3), 5, seed=0)
