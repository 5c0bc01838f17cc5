"""The brand-name paper's physical benchmark test set, made in simulation: its six subsets and how scenes are
chosen so that each subset holds about as many visible brand names as the paper's.

The paper (Sec. V-A): "The benchmark database contains 290 scenes and 710 objects … Single-1 (50 scenes),
Duplicated-2 (90), Multiple-2 (90), Clutter-3 (20), Clutter-5 (20) and Clutter-7 (20)"; in Single, Duplicated and
Multiple every brand name faces up, in the Clutter subsets brand names face up or down and objects are adjacent
and occlude each other. Table II counts 50 / 145 / 159 / 31 / 32 / 59 = 476 visible brand names.

Nothing here touches a database: :class:`SceneSelector` decides, scene by scene, which rendered candidates to keep.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from labeling.criteria import is_visible_brandname
from labeling.vocabulary import BrandFacing, LabelKind, Subset
from synth.generate import GenerateRequest, SceneRecord


@dataclass(frozen=True)
class SubsetPlan:
    """One benchmark subset: ``scenes`` scenes of ``objects`` objects; ``one_product`` makes them copies of one
    product; ``brand_down`` the probability that an object lies brand down; the paper's visible brand names."""

    subset: Subset
    scenes: int
    objects: int
    one_product: bool
    brand_down: float
    paper_visible_brandnames: int

    @property
    def paper_objects(self) -> int:
        return self.scenes * self.objects

    def scaled(self, scale: float) -> SubsetPlan:
        """The same subset with ``scale`` × its scenes (at least one) and the visible brand names in proportion."""
        scenes = max(1, round(self.scenes * scale))
        return replace(
            self, scenes=scenes, paper_visible_brandnames=round(self.paper_visible_brandnames * scenes / self.scenes)
        )

    def admits(self, record: SceneRecord) -> bool:
        """Whether a rendered candidate is a scene of this subset: where every brand name is to face up, each
        object must still face up after settling (one that toppled over is not a Single/Duplicated/Multiple
        scene)."""
        return self.brand_down > 0 or all(o.brand_facing is BrandFacing.up for o in record.objects)

    def request(self, dataset: str, seed: int) -> GenerateRequest:
        """The generator's request for this subset's candidates: one overhead view each, no augmentation."""
        return GenerateRequest(
            dataset=dataset,
            scenes=self.scenes,
            views=1,
            objects=self.objects,
            one_product=self.one_product,
            brand_down=self.brand_down,
            augment=False,
            seed=seed,
            camera="overhead",
        )


PAPER_SUBSETS: tuple[SubsetPlan, ...] = (
    SubsetPlan(Subset.single_1, 50, 1, False, 0.0, 50),
    SubsetPlan(Subset.duplicated_2, 90, 2, True, 0.0, 145),
    SubsetPlan(Subset.multiple_2, 90, 2, False, 0.0, 159),
    SubsetPlan(Subset.clutter_3, 20, 3, False, 0.5, 31),
    SubsetPlan(Subset.clutter_5, 20, 5, False, 0.5, 32),
    SubsetPlan(Subset.clutter_7, 20, 7, False, 0.5, 59),
)
"""The paper's six subsets: 290 scenes, 710 objects, 476 visible brand names."""

CANDIDATES_PER_SCENE = 12
"""Candidates rendered per wanted scene before the selector takes whatever comes (and the shortfall shows)."""


def visible_brandnames(record: SceneRecord) -> int:
    """Brand names at least half visible in the scene's first view, at any angle: what Table II counts."""
    return sum(
        1
        for label in record.views[0].labels
        if label.kind is LabelKind.brandname and is_visible_brandname(label.visible_fraction)
    )


def candidate_number(plan: SubsetPlan, k: int) -> int:
    """The generator's scene number of the subset's ``k``-th candidate: subsets never share a scene."""
    return list(Subset).index(plan.subset) * 1_000_000 + k


def benchmark_scene_name(subset: Subset, k: int) -> str:
    return f"{subset.value}-{k:03d}"


class SceneSelector:
    """Keeps the running count of visible brand names on the straight line from 0 to the subset's target.

    A candidate with ``count`` visible brand names is taken when the total after it stays within half a scene's
    share (target / scenes, at least half a brand name) of the line; after ``CANDIDATES_PER_SCENE`` × scenes
    candidates, every candidate is taken. The result depends only on the candidates' order, so a rebuild from the
    same seed selects the same scenes.
    """

    def __init__(self, scenes: int, target: int) -> None:
        self.scenes, self.target = scenes, target
        self.taken = self.total = self.offered = 0

    @property
    def done(self) -> bool:
        return self.taken >= self.scenes

    def offer(self, count: int) -> bool:
        self.offered += 1
        line = self.target * (self.taken + 1) / self.scenes
        tolerance = max(0.5, 0.5 * self.target / self.scenes)
        if abs(self.total + count - line) <= tolerance or self.offered > CANDIDATES_PER_SCENE * self.scenes:
            self.taken += 1
            self.total += count
            return True
        return False
