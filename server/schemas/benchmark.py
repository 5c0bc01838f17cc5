"""A benchmark dataset's counts per subset beside the brand-name paper's."""

from __future__ import annotations

from pydantic import BaseModel

from labeling.vocabulary import Subset


class PaperCounts(BaseModel):
    scenes: int
    objects: int
    visible_brandnames: int


class BenchmarkSubsetOut(BaseModel):
    """One subset: scenes, objects and visible brand names (accepted, at least half visible, any angle, in each
    scene's first view); ``sample_view_id`` is a view to look at; ``paper`` the paper's counts."""

    subset: Subset
    scenes: int
    objects: int
    visible_brandnames: int
    sample_view_id: int | None
    paper: PaperCounts
