"""Dataset splits grouped by scene: a scene's views never straddle splits."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


class SplitError(ValueError):
    pass


def parse_ratios(text: str) -> dict[str, float]:
    """``"train=0.8,val=0.1,test=0.1"`` → ratios that sum to 1."""
    ratios: dict[str, float] = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise SplitError(f"split: expected name=ratio, got {item!r}")
        try:
            ratios[name.strip()] = float(value)
        except ValueError:
            raise SplitError(f"split: ratio of {name.strip()!r} is not a number: {value!r}") from None
    if any(r < 0 for r in ratios.values()) or abs(sum(ratios.values()) - 1.0) > 1e-6:
        raise SplitError(f"split: ratios must be ≥ 0 and sum to 1, got {sum(ratios.values()):g}")
    return ratios


def split_by_scene(scene_ids: Iterable[int], ratios: dict[str, float], seed: int) -> dict[str, set[int]]:
    """Shuffle the scenes with ``seed`` and cut them by the ratios (rounded, the last split takes the rest)."""
    scenes = np.array(sorted(set(scene_ids)))
    np.random.default_rng(seed).shuffle(scenes)
    out: dict[str, set[int]] = {}
    start = 0
    names = list(ratios)
    for i, name in enumerate(names):
        end = len(scenes) if i == len(names) - 1 else start + round(ratios[name] * len(scenes))
        out[name] = {int(s) for s in scenes[start:end]}
        start = end
    return out


def kfold_by_scene(scene_ids: Iterable[int], k: int, seed: int) -> dict[str, set[int]]:
    """``fold0_train``, ``fold0_val``, … for k folds of the shuffled scenes."""
    scenes = np.array(sorted(set(scene_ids)))
    if k < 2 or k > len(scenes):
        raise SplitError(f"kfold: k must be between 2 and the number of scenes ({len(scenes)}), got {k}")
    np.random.default_rng(seed).shuffle(scenes)
    folds = np.array_split(scenes, k)
    out: dict[str, set[int]] = {}
    for i, fold in enumerate(folds):
        val = {int(s) for s in fold}
        out[f"fold{i}_train"] = {int(s) for s in scenes} - val
        out[f"fold{i}_val"] = val
    return out
