"""The benchmark database: the paper's six test subsets generated in simulation (``synth.benchmark``), written as
scenes of a benchmark dataset with one overhead view each and accepted ground truth; and the per-subset counts of
any benchmark dataset, generated or captured, beside the paper's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from labeling.criteria import is_visible_brandname
from labeling.vocabulary import LabelKind, LabelStatus, Subset
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.db.models import Dataset, Label, Scene, SceneObject, User, View
from server.schemas.benchmark import BenchmarkSubsetOut, PaperCounts
from server.schemas.datasets import DatasetCreate
from server.services.datasets import create_dataset, dataset_by_name
from server.services.errors import InvalidInput, NotFound
from server.services.synthetic import load_catalog, write_scene
from synth.benchmark import (
    CANDIDATES_PER_SCENE,
    PAPER_SUBSETS,
    SceneSelector,
    SubsetPlan,
    benchmark_scene_name,
    candidate_number,
    visible_brandnames,
)
from synth.generate import render_scenes_in_order

Progress = Callable[[int, int, str], None]


@dataclass(frozen=True)
class SubsetCounts:
    """One subset of a benchmark dataset: what it holds and what the paper's holds."""

    subset: Subset
    scenes: int
    objects: int
    visible_brandnames: int
    paper_scenes: int
    paper_objects: int
    paper_visible_brandnames: int

    @property
    def visible_deviation(self) -> float:
        """(ours − paper's) / paper's visible brand names; 0 when the paper's is 0."""
        paper = self.paper_visible_brandnames
        return (self.visible_brandnames - paper) / paper if paper else 0.0


@dataclass(frozen=True)
class BuildReport:
    dataset_id: int
    scenes_written: int
    candidates_rendered: int
    subsets: list[SubsetCounts]


def _plans(scale: float) -> list[SubsetPlan]:
    if not 0 < scale <= 1:
        raise InvalidInput("scale", f"is a fraction of the paper's scene counts in (0, 1], got {scale}")
    return [p.scaled(scale) for p in PAPER_SUBSETS]


def build_benchmark(
    session: Session,
    blobs: BlobStore,
    dataset_name: str,
    user: User,
    *,
    seed: int = 0,
    products: list[str] | None = None,
    scale: float = 1.0,
    workers: int = 1,
    progress: Progress | None = None,
) -> BuildReport:
    """Generate the six subsets into benchmark dataset ``dataset_name`` (created when missing).

    Per subset, candidates are rendered one overhead view at a time and kept or passed over by
    ``SceneSelector`` so that the subset's visible brand names follow the paper's count (``scale`` × the paper's
    scenes and count, for quick builds). Each kept scene is written in its own transaction with its labels
    accepted; a re-run with the same seed selects the same scenes and writes only those not yet there.
    ``workers`` processes render the candidates (a few ahead of the selector, which still takes them in number
    order: the same scenes with any number of workers). ``progress(done, total, subset)`` counts kept scenes.
    """
    plans = _plans(scale)
    if workers < 1:
        raise InvalidInput("workers", f"is the number of rendering processes, at least 1, got {workers}")
    catalog = load_catalog(session, blobs)
    if products:
        unknown = sorted(set(products) - {p.slug for p in catalog})
        if unknown:
            raise InvalidInput("products", f"not textured products of the catalog: {', '.join(unknown)}")
        catalog = [p for p in catalog if p.slug in products]
    wanted = max(p.objects for p in plans if not p.one_product)
    if len(catalog) < wanted:
        raise InvalidInput("products", f"Clutter-7 needs {wanted} different products, {len(catalog)} given")
    dataset = dataset_by_name(session, dataset_name)
    if dataset is not None and dataset.kind is not DatasetKind.benchmark:
        raise InvalidInput("dataset", f"{dataset_name!r} is a {dataset.kind.value} dataset, not a benchmark")
    if dataset is None:
        dataset = create_dataset(session, DatasetCreate(name=dataset_name, kind=DatasetKind.benchmark))
    dataset_id = dataset.id
    there = set(session.scalars(select(Scene.name).where(Scene.dataset_id == dataset_id)))
    session.commit()  # rendering takes minutes: no transaction (SQLite's write lock) while it runs
    total = sum(p.scenes for p in plans)
    done = written = rendered = 0
    for plan in plans:
        names = [benchmark_scene_name(plan.subset, k) for k in range(plan.scenes)]
        if all(name in there for name in names):
            done += plan.scenes
            continue
        selector = SceneSelector(plan.scenes, plan.paper_visible_brandnames)
        numbers = [candidate_number(plan, k) for k in range((CANDIDATES_PER_SCENE + 1) * plan.scenes)]
        # taken in number order whatever the workers: the selection depends on the candidates' order
        request = replace(plan.request(dataset_name, seed), workers=workers)
        candidates = render_scenes_in_order(numbers, request, catalog)
        try:
            for record in candidates:
                rendered += 1
                if not plan.admits(record) or not selector.offer(visible_brandnames(record)):
                    continue
                name = names[selector.taken - 1]
                if name not in there:
                    scene = replace(record, name=name)
                    write_scene(
                        session, blobs, dataset_id, scene, user, subset=plan.subset, status=LabelStatus.accepted
                    )
                    written += 1
                done += 1
                if progress:
                    progress(done, total, plan.subset.value)
                if selector.done:
                    break
        finally:
            candidates.close()
    return BuildReport(dataset_id, written, rendered, benchmark_status(session, dataset_name, scale=scale))


def _dataset(session: Session, dataset: str | int) -> Dataset:
    row = session.get(Dataset, dataset) if isinstance(dataset, int) else dataset_by_name(session, dataset)
    if row is None:
        raise NotFound("dataset", dataset if isinstance(dataset, int) else repr(dataset))
    return row


def benchmark_samples(session: Session, dataset: str | int) -> dict[Subset, int]:
    """Per subset, the id of one view to show: the first view of its first scene (by name)."""
    row = _dataset(session, dataset)
    first = session.execute(
        select(Scene.subset, func.min(View.id))
        .join(View, View.scene_id == Scene.id)
        .where(Scene.dataset_id == row.id, Scene.subset.is_not(None), View.parent_view_id.is_(None))
        .group_by(Scene.subset)
    ).all()
    return {subset: view_id for subset, view_id in first if subset is not None}


def benchmark_status(session: Session, dataset: str | int, *, scale: float = 1.0) -> list[SubsetCounts]:
    """Per subset: scenes, objects and visible brand names (accepted brand-name labels at least half visible, in
    the scene's first view that is not an augmented copy) of the dataset (a name or an id), beside the paper's
    (× ``scale``)."""
    plans = _plans(scale)
    row = _dataset(session, dataset)
    scenes = dict(
        session.execute(
            select(Scene.subset, func.count(Scene.id)).where(Scene.dataset_id == row.id).group_by(Scene.subset)
        ).all()
    )
    objects = dict(
        session.execute(
            select(Scene.subset, func.count(SceneObject.id))
            .join(SceneObject, SceneObject.scene_id == Scene.id)
            .where(Scene.dataset_id == row.id)
            .group_by(Scene.subset)
        ).all()
    )
    first_view = (
        select(func.min(View.id))
        .where(View.scene_id == Scene.id, View.parent_view_id.is_(None))
        .correlate(Scene)
        .scalar_subquery()
    )
    fractions = session.execute(
        select(Scene.subset, Label.visible_fraction)
        .join(View, View.scene_id == Scene.id)
        .join(Label, Label.view_id == View.id)
        .where(
            Scene.dataset_id == row.id,
            View.id == first_view,
            Label.kind == LabelKind.brandname,
            Label.status == LabelStatus.accepted,
        )
    ).all()
    visible: dict[Subset, int] = {}
    for subset, fraction in fractions:
        if subset is not None and is_visible_brandname(fraction):
            visible[subset] = visible.get(subset, 0) + 1
    return [
        SubsetCounts(
            plan.subset,
            scenes.get(plan.subset, 0),
            objects.get(plan.subset, 0),
            visible.get(plan.subset, 0),
            plan.scenes,
            plan.paper_objects,
            plan.paper_visible_brandnames,
        )
        for plan in plans
    ]


def benchmark_out(session: Session, dataset_id: int) -> list[BenchmarkSubsetOut]:
    """``benchmark_status`` of a dataset with a sample view per subset, as the API and the benchmark page show it."""
    samples = benchmark_samples(session, dataset_id)
    return [
        BenchmarkSubsetOut(
            subset=r.subset,
            scenes=r.scenes,
            objects=r.objects,
            visible_brandnames=r.visible_brandnames,
            sample_view_id=samples.get(r.subset),
            paper=PaperCounts(
                scenes=r.paper_scenes, objects=r.paper_objects, visible_brandnames=r.paper_visible_brandnames
            ),
        )
        for r in benchmark_status(session, dataset_id)
    ]
