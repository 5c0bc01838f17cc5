"""Pre-labelling on a Dask cluster (a local one: 2 worker processes of 1 thread): the drafts it stores are those of
a local run on a copy of the same views, after a partial run and its resume too, a cancel keeps the written chunks
with a bounded number in flight, a blob the workers cannot read fails the job naming it, and ``prelabel run
--scheduler`` uses the cluster or says in one line that it cannot reach it."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from sqlalchemy import select

from labeling.prelabel.checkpoints import to_bytes
from labeling.prelabel.inputs import gray_input
from labeling.prelabel.nets import BrandModel, NetConfig, build
from labeling.vocabulary import LabelKind, LabelSource
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import JobStatus, Role
from server.db.models import Job, Label, PrelabelModel, Product, Scene, User, View
from server.jobs_runner import run_job
from server.services import jobs, prelabel_run
from server.services.errors import Cancelled
from server.services.labels import delete_label
from server.services.prelabel_data import decode_colour, labelled_views, unlabelled_views
from server.services.prelabel_models import import_model
from server.services.prelabel_run import BlobMissing, ChunkTask, draft_chunk, prelabel_dataset
from tests.conftest import TEXTPNP, Run
from tests.synthetic import Rendered, write_dataset

# what is tested is where the work runs; the database only stores it, and test_prelabel.py runs the same chunk
# transactions on both backends
pytestmark = pytest.mark.sqlite_only

Stored = dict[tuple[str, int], list[tuple[Any, ...]]]


@pytest.fixture(scope="module")
def cluster() -> Iterator[Any]:
    """A local Dask cluster as tests/synth/test_generate.py starts one: 2 worker processes of 1 thread each."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as running:  # type: ignore[no-untyped-call]
        yield running


@pytest.fixture(scope="module")
def dask(cluster: Any) -> Iterator[Any]:
    from distributed import Client

    with Client(cluster) as client:  # type: ignore[no-untyped-call]
        yield client


@pytest.fixture
def twins(database: Database, blobs: BlobStore, single_scenes: Rendered) -> tuple[int, int]:
    """The first two of the session's single-object scenes (12 views) written twice: datasets ``here`` and
    ``there`` (the same images, so the same blobs)."""
    two = Rendered(single_scenes.scenes[:2], single_scenes.request)
    return write_dataset(database, blobs, two, "here"), write_dataset(database, blobs, two, "there")


@pytest.fixture(scope="module")
def brand_checkpoint(single_scenes: Rendered) -> bytes:
    """A tiny factored brand-name model, untrained (seeded weights): its segmenter's bias puts 1% of a view's
    pixels over the threshold, so it finds a few brand names per view, at every angle, in milliseconds."""
    torch.manual_seed(0)
    config = NetConfig(
        kind="brandname",
        in_channels=1,
        out_channels=1,
        base=4,
        levels=2,
        scale=0.25,
        classes=("demo-aurora", "demo-borealis", "demo-cometa"),
        classifier_base=4,
    )
    net = build(config)
    assert isinstance(net, BrandModel)
    net.eval()
    colour = decode_colour(single_scenes.scenes[0].views[0].colour_png)
    with torch.no_grad():
        logits = net.segmenter(torch.from_numpy(gray_input(colour, config.scale))[None]).numpy()
        bias = net.segmenter.head.bias
        assert bias is not None
        bias -= float(np.percentile(logits, 99))
    return to_bytes(net)


def _admin(database: Database) -> int:
    with database.read_session() as session:
        return int(session.scalar(select(User.id).where(User.role == Role.admin).order_by(User.id)) or 0)


def _model(database: Database, blobs: BlobStore, checkpoint: bytes) -> int:
    with database.write_session() as session:
        return import_model(session, blobs, checkpoint, "model", None).id


def _unlabel(database: Database, dataset_id: int, kind: LabelKind, every: int) -> None:
    """Delete the ``kind`` labels of every ``every``-th view of the dataset."""
    with database.write_session() as session:
        user = session.get(User, _admin(database))
        assert user is not None
        views = session.scalars(
            select(View.id).join(Scene).where(Scene.dataset_id == dataset_id).order_by(View.id)
        ).all()
        for view_id in views[::every]:
            for label in session.scalars(select(Label).where(Label.view_id == view_id, Label.kind == kind)):
                delete_label(session, label.id, user)


def _drafts(database: Database, dataset_id: int) -> Stored:
    """The pre-labeller's drafts on each view of the dataset (by scene name and view index), in stored order."""
    out: Stored = {}
    with database.read_session() as session:
        rows = session.execute(
            select(Scene.name, View.index, Label)
            .join(View, View.id == Label.view_id)
            .join(Scene, Scene.id == View.scene_id)
            .where(Scene.dataset_id == dataset_id, Label.source == LabelSource.prelabel)
            .order_by(Label.id)
        ).all()
        for scene, index, d in rows:
            out.setdefault((scene, index), []).append(
                (d.kind, d.product_id, d.instance, d.polygon, d.score, d.reading_deg, d.status)
            )
    return out


def _always(fraction: float, message: str) -> bool:
    return True


def test_a_dask_run_stores_the_drafts_of_a_local_run(
    database: Database,
    blobs: BlobStore,
    twins: tuple[int, int],
    object_checkpoint: bytes,
    dask: Any,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    here, there = twins
    monkeypatch.setattr(prelabel_run, "CHUNK", 2)  # 3 chunks over the 2 workers
    for dataset in twins:
        _unlabel(database, dataset, LabelKind.object, every=2)
    model = _model(database, blobs, object_checkpoint)
    local = prelabel_dataset(database, blobs, here, model, _admin(database), _always)
    messages: list[str] = []

    def report(fraction: float, message: str) -> bool:
        messages.append(message)
        return True

    remote = prelabel_dataset(database, blobs, there, model, _admin(database), report, client=dask)
    assert remote["views"] == local["views"] == 6 and remote["labels"] == local["labels"] >= 6
    assert _drafts(database, there) == _drafts(database, here) and len(_drafts(database, here)) == 6
    assert messages[0] == "6 views to pre-label on a Dask cluster of 2 worker thread(s)"
    assert [m.split(",")[0] for m in messages[1:]] == ["views 2/6", "views 4/6", "views 6/6"]
    assert all(m.endswith(" views/s") for m in messages[1:])


def test_brand_drafts_after_a_partial_dask_run_and_its_resume_match_a_local_run(
    database: Database, blobs: BlobStore, twins: tuple[int, int], brand_checkpoint: bytes, dask: Any
) -> None:
    here, there = twins
    for dataset in twins:
        _unlabel(database, dataset, LabelKind.brandname, every=4)
    model = _model(database, blobs, brand_checkpoint)
    local = prelabel_dataset(database, blobs, here, model, _admin(database), _always)
    first = prelabel_dataset(database, blobs, there, model, _admin(database), _always, limit=1, client=dask)
    assert first["views"] == 1
    assert len(_drafts(database, there)) == 1 and set(_drafts(database, there)) < set(_drafts(database, here))
    rest = prelabel_dataset(database, blobs, there, model, _admin(database), _always, client=dask)
    assert rest["views"] == local["views"] - 1 == 2
    drafts = _drafts(database, here)
    assert _drafts(database, there) == drafts
    found = [d for view in drafts.values() for d in view]
    assert len(found) >= 6 and {d[0] for d in found} == {LabelKind.brandname}
    assert len({d[5] for d in found}) > 3  # reading directions of all kinds, not one repeated
    # before rounding too: a worker's drafts are this process's to the last bit (on the same intra-op threads)
    with database.read_session() as session:
        refs = labelled_views(session, here, [LabelKind.object])[:2]
        digest = session.scalars(select(PrelabelModel.checkpoint_blob).where(PrelabelModel.id == model)).one()
        products = dict(session.execute(select(Product.slug, Product.id)).all())
    task = ChunkTask(digest, str(blobs.root.resolve()), LabelKind.brandname, products, torch.get_num_threads())
    raw = draft_chunk(brand_checkpoint, task, refs)
    assert dask.submit(draft_chunk, brand_checkpoint, task, refs, pure=False).result() == raw
    assert sum(map(len, raw)) >= 4


def test_a_cancelled_dask_run_keeps_its_written_chunks_bounds_what_is_in_flight_and_resumes(
    database: Database,
    blobs: BlobStore,
    twins: tuple[int, int],
    object_checkpoint: bytes,
    dask: Any,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    here, there = twins
    monkeypatch.setattr(prelabel_run, "CHUNK", 1)
    for dataset in twins:
        _unlabel(database, dataset, LabelKind.object, every=2)
    model = _model(database, blobs, object_checkpoint)
    prelabel_dataset(database, blobs, here, model, _admin(database), _always)
    counting = _Counting(dask)
    proxy: Any = counting  # stands in for the client

    def stop_after_first_chunk(fraction: float, message: str) -> bool:
        counting.written += message.startswith("views ")
        return counting.written < 1

    with pytest.raises(Cancelled, match="cancelled after 1 of 6 views"):
        prelabel_dataset(database, blobs, there, model, _admin(database), stop_after_first_chunk, client=proxy)
    # 2 chunks per worker thread in flight: 4 submitted before the first was written, none after the cancel
    assert counting.most_ahead == 4 and len(counting.futures) == 4
    assert all(f.status in ("cancelled", "finished") for f in counting.futures[1:])
    done = _drafts(database, there)
    assert len(done) == 1 and set(done) < set(_drafts(database, here))
    rest = prelabel_dataset(database, blobs, there, model, _admin(database), _always, client=dask)
    assert rest["views"] == 5 and _drafts(database, there) == _drafts(database, here)


class _Counting:
    """A Dask client that counts the chunks submitted ahead of those written."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.futures: list[Any] = []
        self.written = 0
        self.most_ahead = 0

    def submit(self, *args: Any, **kwargs: Any) -> Any:
        future = self.client.submit(*args, **kwargs)
        self.futures.append(future)
        self.most_ahead = max(self.most_ahead, len(self.futures) - self.written)
        return future

    def __getattr__(self, name: str) -> Any:
        return getattr(self.client, name)


def test_a_blob_missing_on_the_workers_fails_the_job_naming_it(
    database: Database,
    blobs: BlobStore,
    twins: tuple[int, int],
    object_checkpoint: bytes,
    dask: Any,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    _, there = twins
    monkeypatch.setattr(prelabel_run, "CHUNK", 2)
    _unlabel(database, there, LabelKind.object, every=2)
    model = _model(database, blobs, object_checkpoint)
    with database.read_session() as session:
        refs = unlabelled_views(session, there, LabelKind.object)
    missing = refs[3]  # in the second chunk; its image is also the other dataset's, and nothing else's
    blobs.path(missing.colour_blob).unlink()
    with database.write_session() as session:
        user = session.get(User, _admin(database))
        job_id = jobs.create_job(session, "prelabel-run", {}, user).id
    status, message = run_job(
        database,
        job_id,
        lambda report: prelabel_dataset(database, blobs, there, model, _admin(database), report, client=dask),
    )
    assert status is JobStatus.failed
    assert message.startswith(f"view {missing.id}: blob {missing.colour_blob} is not in the blob store at ")
    assert "must be on storage every worker shares" in message
    with database.read_session() as session:
        job = session.get(Job, job_id)
        assert job is not None and job.message == message
    assert len(_drafts(database, there)) == 2  # the first chunk was written before the second failed
    with pytest.raises(BlobMissing, match=missing.colour_blob):  # a local run names it too
        prelabel_dataset(database, blobs, there, model, _admin(database), _always)


def test_prelabel_run_on_a_scheduler_and_an_unreachable_one(
    textpnp: Run,
    tmp_path: Path,
    db_url: str,
    database: Database,
    blobs: BlobStore,
    single_scenes: Rendered,
    object_checkpoint: bytes,
    cluster: Any,
) -> None:
    dataset = write_dataset(database, blobs, Rendered(single_scenes.scenes[:1], single_scenes.request), "one")
    _unlabel(database, dataset, LabelKind.object, every=3)
    model = _model(database, blobs, object_checkpoint)
    # the unreachable scheduler's client gives up after its 10 s timeout: wait for it beside the real run
    env = {**os.environ, "TEXTPNP_DATA_DIR": str(tmp_path / "data"), "TEXTPNP_DATABASE_URL": db_url}
    unreachable = subprocess.Popen(
        [
            str(TEXTPNP),
            "prelabel",
            "run",
            "--dataset",
            "one",
            "--model",
            str(model),
            "--scheduler",
            "tcp://127.0.0.1:1",
        ],
        env=env,
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    ran = textpnp(
        "prelabel", "run", "--dataset", "one", "--model", str(model), "--scheduler", cluster.scheduler_address
    )
    assert "draft label(s) on 2 view(s)" in ran.stdout
    assert len(_drafts(database, dataset)) == 2
    out, err = unreachable.communicate(timeout=60)
    assert unreachable.returncode == 1 and out == ""
    errors = [line for line in err.splitlines() if line.startswith("error:")]  # after the migration's log line
    assert errors == [err.splitlines()[-1]] and "Traceback" not in err
    assert errors[0].startswith("error: --scheduler: cannot reach tcp://127.0.0.1:1 (")
    with database.read_session() as session:  # the failed command recorded no job
        assert [j.params["scheduler"] for j in session.scalars(select(Job))] == [cluster.scheduler_address]
