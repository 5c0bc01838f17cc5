"""The placement trials read back for the API and pages (issue 19): runs with their trial counts, pages of trials,
one trial's whole record and its key frames. Writing them is :mod:`server.services.trials_store`'s job.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from labeling.vocabulary import Subset
from server.blobs import BlobStore
from server.db.enums import DatasetKind
from server.db.models import Dataset, Product, Scene, Trial, TrialRun
from server.schemas.trials import KEYFRAME_URL, KeyframeOut, TransitionOut, TrialDetailOut, TrialOut, TrialRunOut
from server.services.errors import NotFound
from server.services.queries import get_or_404, paginate
from server.services.trials_store import benchmark_dataset, get_run

MOMENTS = ("perceive", "grasp", "lift", "place")  # the key frames' display order; others follow by name


def benchmark_names(session: Session) -> list[str]:
    """The names of every benchmark dataset, by name."""
    return list(
        session.scalars(select(Dataset.name).where(Dataset.kind == DatasetKind.benchmark).order_by(Dataset.name))
    )


def list_runs(session: Session, benchmark: str | None = None) -> list[TrialRunOut]:
    """Every run (of ``benchmark`` when given), newest first, with its stored trial count."""
    stmt = select(TrialRun, Dataset.name).join(Dataset, Dataset.id == TrialRun.dataset_id)
    if benchmark is not None:
        stmt = stmt.where(Dataset.id == benchmark_dataset(session, benchmark).id)
    rows = session.execute(stmt.order_by(TrialRun.created_at.desc(), TrialRun.id.desc())).all()
    counts = dict(
        session.execute(
            select(Trial.run_id, func.count(Trial.id))
            .where(Trial.run_id.in_([r.id for r, _ in rows]))
            .group_by(Trial.run_id)
        ).all()
    )
    return [run_out(run, name, counts.get(run.id, 0)) for run, name in rows]


def run_out(run: TrialRun, benchmark: str, trials: int) -> TrialRunOut:
    return TrialRunOut(
        id=run.id,
        dataset_id=run.dataset_id,
        benchmark=benchmark,
        method=run.method,
        perception=run.perception,
        model_id=run.model_id,
        seed=run.seed,
        cell=run.cell,
        created_at=run.created_at,
        finished_at=run.finished_at,
        trials=trials,
    )


def list_trials(
    session: Session, offset: int, limit: int, run_id: int | None = None, subset: Subset | None = None
) -> tuple[list[TrialOut], int]:
    """One page of trials by id (of run ``run_id``, of ``subset``) and the count of all that match."""
    stmt = select(Trial).order_by(Trial.id)
    if run_id is not None:
        get_run(session, run_id)
        stmt = stmt.where(Trial.run_id == run_id)
    if subset is not None:
        stmt = stmt.where(Trial.subset == subset)
    rows, count = paginate(session, stmt, offset, limit)
    return trials_out(session, rows), count


def trials_out(session: Session, rows: Sequence[Trial]) -> list[TrialOut]:
    scenes = _names(session, Scene.id, Scene.name, {t.scene_id for t in rows})
    products = _names(session, Product.id, Product.slug, {t.product_id for t in rows})
    methods = _names(session, TrialRun.id, TrialRun.method, {t.run_id for t in rows})
    return [
        TrialOut(
            id=t.id,
            run_id=t.run_id,
            method=methods[t.run_id],
            scene_id=t.scene_id,
            scene=scenes[t.scene_id],
            instance=t.instance,
            product_id=t.product_id,
            product=products[t.product_id],
            subset=t.subset,
            brand_facing=t.brand_facing,
            bin=t.bin,
            retry=t.retry,
            attempted=t.attempted,
            outcomes=t.outcomes,
            succeeded=t.succeeded,
            final_place=t.final_place,
            failure=t.failure,
            sim_seconds=t.sim_seconds,
            seed=t.seed,
            created_at=t.created_at,
        )
        for t in rows
    ]


def _names(session: Session, key: Any, value: Any, ids: set[int]) -> dict[int, Any]:
    return dict(session.execute(select(key, value).where(key.in_(ids))).all()) if ids else {}


def _moment_order(moment: str) -> tuple[int, str]:
    return (MOMENTS.index(moment) if moment in MOMENTS else len(MOMENTS), moment)


def get_trial(session: Session, trial_id: int) -> Trial:
    return get_or_404(session, Trial, trial_id, "trial")


def trial_detail(session: Session, trial_id: int) -> TrialDetailOut:
    """Trial ``trial_id`` with its state log, traces, timings, final pose and key-frame URLs."""
    trial = get_trial(session, trial_id)
    run = get_run(session, trial.run_id)
    base = trials_out(session, [trial])[0]
    keyframes = [
        KeyframeOut(moment=m, digest=trial.keyframes[m], url=KEYFRAME_URL.format(trial_id=trial.id, moment=m))
        for m in sorted(trial.keyframes, key=_moment_order)
    ]
    return TrialDetailOut(
        **base.model_dump(),
        perception=run.perception,
        transitions=[TransitionOut(**t) for t in trial.transitions],
        traces=trial.traces,
        seconds=trial.seconds,
        final_T_world_obj=trial.final_T_world_obj,
        keyframes=keyframes,
    )


def keyframe(session: Session, blobs: BlobStore, trial_id: int, moment: str) -> tuple[bytes, str]:
    """The PNG bytes and digest of trial ``trial_id``'s key frame at ``moment``."""
    trial = get_trial(session, trial_id)
    digest = trial.keyframes.get(moment)
    if digest is None:
        raise NotFound(f"key frame {moment!r:.40} of trial", trial_id)
    return blobs.get(digest), digest
