"""Object pre-labeller quality and speed on a synthetic single-object dataset (issue: semi-automatic pre-labeller).

Renders 25 scenes × 10 views with one object each, keeps the synthetic object labels of N random views (50, then
20) and deletes those of the rest, trains an object FCN on them through the training service (default options,
10% of the labelled views held out), pre-labels the unlabelled views through the run service (predict, polygon,
store the draft) and scores the drafts of the same 200 test views against their synthetic ground truth.
Targets on a 2-core machine: mean IoU ≥ 0.95 with 50 labels, ≥ 0.92 with 20, training ≤ 3 min, ≥ 50 views/s.

    python bench/prelabel_bench.py [--scenes 25] [--views 10] [--steps 500]
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
from pathlib import Path

import numpy as np
from demo_db import demo_db
from sqlalchemy import select

from labeling.masks import iou, polygon_mask
from labeling.vocabulary import LabelKind, LabelSource
from server.db.engine import Database
from server.db.models import Label, User, View
from server.services.labels import delete_label
from server.services.prelabel_run import prelabel_dataset
from server.services.prelabel_train import TrainRequest, train_model
from server.services.synthetic import generate
from synth.generate import GenerateRequest

Masks = dict[int, np.ndarray]


def _masks(db: Database, source: LabelSource) -> Masks:
    out: Masks = {}
    with db.read_session() as session:
        views = {v.id: v for v in session.scalars(select(View))}
        for label in session.scalars(select(Label).where(Label.kind == LabelKind.object, Label.source == source)):
            v = views[label.view_id]
            mask = polygon_mask(label.polygon, v.width, v.height)
            out[v.id] = out[v.id] | mask if v.id in out else mask
    return out


def _drop_labels(db: Database, view_ids: set[int], user_id: int, source: LabelSource | None = None) -> None:
    with db.write_session() as session:
        user = session.get(User, user_id)
        assert user is not None
        stmt = select(Label.id).where(Label.view_id.in_(view_ids), Label.kind == LabelKind.object)
        if source is not None:
            stmt = stmt.where(Label.source == source)
        for label_id in list(session.scalars(stmt)):
            delete_label(session, label_id, user)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=25)
    parser.add_argument("--views", type=int, default=10)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--test", type=int, default=200)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    print(f"cores: {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        db, blobs, user_id = demo_db(Path(tmp), "prelabel")
        with db.write_session() as session:
            user = session.get(User, user_id)
            assert user is not None
            request = GenerateRequest("single", args.scenes, args.views, 1, augment=False, seed=3, workers=2)
            dataset_id = generate(session, blobs, request, user).dataset_id
        truth = _masks(db, LabelSource.synthetic)
        ids = sorted(truth)
        order = [ids[i] for i in np.random.default_rng(0).permutation(len(ids))]
        test, pool = order[: args.test], order[args.test :]
        print(f"dataset: {len(ids)} views, {len(test)} test views")
        _drop_labels(db, set(test), user_id)
        for labelled in (50, 20):
            _drop_labels(db, set(pool[labelled:]), user_id)
            _drop_labels(db, set(test), user_id, LabelSource.prelabel)
            trained = train_model(
                db, blobs, TrainRequest(dataset_id=dataset_id, steps=args.steps), user_id, lambda f, m: True
            )
            run = prelabel_dataset(db, blobs, dataset_id, trained["model_id"], user_id, lambda f, m: True)
            drafts = _masks(db, LabelSource.prelabel)
            scores = [iou(drafts.get(v, np.zeros_like(truth[v])), truth[v]) for v in test]
            print(
                f"mean IoU {labelled} labels: {np.mean(scores):.4f} (min {np.min(scores):.3f}, "
                f"held-out {trained['heldout_iou']:.4f}, trained on {trained['train_views']} views)"
            )
            print(f"train time: {trained['train_seconds']:.1f} s ({labelled} labels)")
            print(f"prelabel views/s: {run['views_per_s']:.1f} ({run['views']} views, {run['labels']} drafts stored)")
        db.dispose()


if __name__ == "__main__":
    main()
