"""Pre-labelling a dataset with a model: predict, outline (mask → polygon), store as draft labels.

Views are handled in chunks, each written in one transaction, so a cancelled or interrupted run keeps what it
finished and a re-run continues with the views still unlabelled. Decoding runs in threads ahead of the net.

With a Dask ``client`` (docs/prelabel-cluster.md) the cluster's workers do each chunk's CPU work (decode the
images, run the net, outline the masks) from the checkpoint, sent to every worker once, and the blob dir, which
they read at the same path (it must be on storage they all share; they never touch the database); this process
writes their drafts chunk by chunk, in the views' order, exactly as a local run does. The chunks are the local
run's (the net sees the same batches) and the workers run the net on this process's intra-op thread count
(torch CPU results can depend on it), so the stored drafts are a local run's, given the same kind of CPU.
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Generator, Iterable, Iterator, Sequence
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import cv2
import numpy as np
import torch
from numpy.typing import NDArray
from sqlalchemy import select

from labeling.formats.model import prediction_map_path
from labeling.masks import mask_polygon
from labeling.prelabel.brandnames import class_map, segment_brandnames
from labeling.prelabel.inputs import object_input
from labeling.prelabel.nets import Net, NetConfig, UNet
from labeling.prelabel.objects import ViewImages, predict_objects
from labeling.vocabulary import LabelKind, LabelSource, LabelStatus
from server.blobs import BlobStore
from server.db.engine import Database
from server.db.enums import ModelKind
from server.db.models import Product, Scene, User, View
from server.schemas.labels import LabelFields
from server.services.datasets import get_dataset
from server.services.errors import Cancelled, InvalidInput, ServiceError
from server.services.labels import add_labels
from server.services.prelabel_data import ViewRef, decode_colour, load_view, prefetch, unlabelled_views
from server.services.prelabel_models import check_net, get_model, load_net

if TYPE_CHECKING:
    from distributed import Client, Future

log = logging.getLogger(__name__)
Report = Callable[[float, str], bool]
T = TypeVar("T")

CHUNK = 32
TOLERANCE_PX = 1.0  # polygon simplification: ≤ 1 px from the mask's outline
IN_FLIGHT_PER_THREAD = 2  # chunks submitted to a Dask cluster ahead of the writer, per worker thread
# kind, product, instance, polygon, score, reading direction (brand names)
Draft = tuple[LabelKind, int | None, int, list[list[list[float]]], float, float | None]
Predicted = Generator[tuple[list[ViewRef], list[list[Draft]]], None, None]  # each chunk's views and drafts, in order


class BlobMissing(ServiceError):
    """A view's image is not in the blob store where the pre-labeller reads it (on a Dask worker: not on the
    shared storage); the message names the view, the blob and the place."""


def _chunks(items: Iterator[T], size: int) -> Iterator[list[T]]:
    chunk: list[T] = []
    for item in items:
        chunk.append(item)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def _polygon(mask: NDArray[np.bool_]) -> list[list[list[float]]]:
    return [[[x, y] for x, y in part] for part in mask_polygon(mask, TOLERANCE_PX, min_area_px=4.0)]


def _object_drafts(net: UNet, loaded: Sequence[tuple[ViewRef, ViewImages]]) -> list[list[Draft]]:
    out = []
    for (ref, _), found in zip(loaded, predict_objects(net, [v for _, v in loaded]), strict=True):
        single = ref.objects[0] if len(ref.objects) == 1 else None
        drafts: list[Draft] = []
        for i, m in enumerate(found):
            instance, product = single if single else (i + 1, None)
            polygon = _polygon(m.mask)
            if polygon:
                drafts.append((LabelKind.object, product, instance, polygon, m.score, None))
        out.append(drafts)
    return out


def _brand_drafts(
    net: Net, loaded: Sequence[tuple[ViewRef, ViewImages]], product_ids: dict[str, int]
) -> list[list[Draft]]:
    out = []
    for ref, view in loaded:
        instance_of: dict[int, int] = {}
        for instance, product_id in ref.objects:  # a brand draft names the scene's instance of its product
            instance_of.setdefault(product_id, instance)
        drafts: list[Draft] = []
        for m in segment_brandnames(net, view.colour):
            product = product_ids.get(m.product)
            polygon = _polygon(m.mask)
            if polygon:
                instance = instance_of.get(product, 0) if product is not None else 0
                reading = round(m.reading_deg, 3)
                drafts.append((LabelKind.brandname, product, instance, polygon, m.score, reading))
        out.append(drafts)
    return out


def _load(blobs: BlobStore, ref: ViewRef, config: NetConfig, kind: LabelKind) -> tuple[ViewRef, ViewImages]:
    """A view's images decoded (and, for an object net, its input prepared); a missing blob is a
    :class:`BlobMissing` naming it."""
    try:
        _, colour, depth = load_view(blobs, ref, config.uses_depth)
    except FileNotFoundError as exc:
        digest = Path(str(exc.filename)).name
        raise BlobMissing(
            f"view {ref.id}: blob {digest} is not in the blob store at {blobs.root} on {socket.gethostname()}"
        ) from None
    prepared = object_input(colour, depth, config.scale, config.uses_depth) if kind is LabelKind.object else None
    return ref, ViewImages(colour, depth, len(ref.objects) or None, prepared)


def _predict(
    net: Net, kind: LabelKind, loaded: Sequence[tuple[ViewRef, ViewImages]], product_ids: dict[str, int]
) -> list[list[Draft]]:
    """One chunk's drafts per view: the CPU-heavy part, here or on a Dask worker."""
    if isinstance(net, UNet) and kind is LabelKind.object:
        return _object_drafts(net, loaded)
    return _brand_drafts(net, loaded, product_ids)


def _write(db: Database, refs: Sequence[ViewRef], drafts: list[list[Draft]], user_id: int | None) -> tuple[int, int]:
    """Store a chunk's drafts in one short transaction; returns (written, dropped: refused by the label checks)."""
    written = dropped = 0
    with db.write_session() as session:
        user = session.get(User, user_id) if user_id is not None else None
        if user is None:
            raise InvalidInput("user", "a pre-labelling run needs the user it writes drafts for")
        for ref, view_drafts in zip(refs, drafts, strict=True):
            view = session.get(View, ref.id)
            if view is None:  # deleted while we predicted
                continue
            fields = [
                LabelFields(
                    kind=kind,
                    product_id=product,
                    instance=instance,
                    polygon=polygon,
                    source=LabelSource.prelabel,
                    status=LabelStatus.draft,
                    score=round(min(max(score, 0.0), 1.0), 4),
                    reading_deg=reading,
                )
                for kind, product, instance, polygon, score, reading in view_drafts
            ]
            added, problems = add_labels(session, view, fields, user)
            for problem in problems:
                log.warning("view %d: a draft left out: %s", view.id, problem.message)
            written += len(added)
            dropped += len(problems)
        session.commit()
    return written, dropped


def _here(
    net: Net, kind: LabelKind, blobs: BlobStore, refs: Sequence[ViewRef], product_ids: dict[str, int]
) -> Predicted:
    """The chunks predicted in this process, their views decoded in loader threads ahead of the net."""
    config = net.config
    for chunk in _chunks(prefetch(lambda ref: _load(blobs, ref, config, kind), refs), CHUNK):
        yield [ref for ref, _ in chunk], _predict(net, kind, chunk, product_ids)


@dataclass(frozen=True)
class ChunkTask:
    """What a Dask worker needs besides the checkpoint and the chunk's views: no database, only the blob dir."""

    checkpoint: str  # the checkpoint's digest: a worker loads each checkpoint once
    blob_root: str  # the blob dir, at the same (absolute) path on every worker
    kind: LabelKind
    product_ids: dict[str, int]  # product slug → id, for brand-name drafts
    threads: int  # torch intra-op threads: the client's, so the results are a local run's


_worker_nets: dict[str, Net] = {}
_worker_lock = threading.Lock()


def _worker_net(digest: str, checkpoint: bytes) -> Net:
    """The checkpoint's net, loaded once per worker process (through the same checks as a registered model)."""
    with _worker_lock:
        net = _worker_nets.get(digest)
        if net is None:
            _worker_nets.clear()  # one checkpoint at a time per worker process
            net = _worker_nets[digest] = check_net(checkpoint, None)
        return net


def draft_chunk(checkpoint: bytes, task: ChunkTask, refs: list[ViewRef]) -> list[list[Draft]]:
    """A chunk's drafts per view, on a Dask worker: decode the views from the shared blob dir, run the net,
    outline the masks."""
    net = _worker_net(task.checkpoint, checkpoint)
    if torch.get_num_threads() != task.threads:  # set in the thread that runs the net; kept, as restoring it
        torch.set_num_threads(task.threads)  # could change it under a chunk running beside this one
    blobs = BlobStore(Path(task.blob_root))
    try:
        loaded = [_load(blobs, ref, net.config, task.kind) for ref in refs]
    except BlobMissing as exc:
        raise BlobMissing(
            f"{exc.message}: Dask workers read the views from the blob dir at that path, so it must be on "
            "storage every worker shares (docs/prelabel-cluster.md)"
        ) from None
    return _predict(net, task.kind, loaded, task.product_ids)


def _threads(client: Client) -> int:
    """The cluster's worker threads, all workers together."""
    return sum(client.nthreads().values())  # type: ignore[no-untyped-call]


def _on_cluster(client: Client, checkpoint: bytes, task: ChunkTask, chunks: Iterable[list[ViewRef]]) -> Predicted:
    """The chunks predicted by the cluster's workers, yielded in order, with a bounded number in flight. Closing
    the generator (a cancel, a failure) cancels the chunks not yet yielded."""
    todo = list(chunks)
    if not todo:
        return
    shared = client.scatter(checkpoint, broadcast=True, hash=False)  # type: ignore[no-untyped-call]
    window = max(2, IN_FLIGHT_PER_THREAD * _threads(client))
    pending: deque[tuple[list[ViewRef], Future[list[list[Draft]]]]] = deque()
    try:
        for chunk in todo:
            pending.append((chunk, client.submit(draft_chunk, shared, task, chunk, pure=False)))
            while len(pending) >= window:
                refs, future = pending.popleft()
                yield refs, future.result()
        while pending:
            refs, future = pending.popleft()
            yield refs, future.result()
    finally:
        if pending:
            log.info("cancelling %d chunk(s) in flight", len(pending))
            client.cancel([future for _, future in pending])  # type: ignore[no-untyped-call]
        shared.release()


def prelabel_dataset(
    db: Database,
    blobs: BlobStore,
    dataset_id: int,
    model_id: int,
    user_id: int | None,
    report: Report,
    limit: int | None = None,
    client: Client | None = None,
) -> dict[str, Any]:
    """Store the model's drafts on every view of the dataset without labels of its kind; returns counts.

    With a Dask ``client`` the workers predict (module docstring) and this process writes; the drafts are the
    same as without one."""
    start = time.perf_counter()
    with db.read_session() as session:
        get_dataset(session, dataset_id)
        net = load_net(session, blobs, model_id)
        digest = get_model(session, model_id).checkpoint_blob
        kind = LabelKind.object if net.config.kind == ModelKind.object.value else LabelKind.brandname
        refs = unlabelled_views(session, dataset_id, kind, limit)
        product_ids = dict(session.execute(select(Product.slug, Product.id)).all())
    total = len(refs)
    views = labels = dropped = 0
    if client is None:
        report(0.0, f"{total} views to pre-label")
        predicted = _here(net, kind, blobs, refs, product_ids)
    else:
        report(0.0, f"{total} views to pre-label on a Dask cluster of {_threads(client)} worker thread(s)")
        task = ChunkTask(digest, str(blobs.root.resolve()), kind, product_ids, torch.get_num_threads())
        predicted = _on_cluster(client, blobs.get(digest), task, _chunks(iter(refs), CHUNK))
    with closing(predicted):
        for chunk, drafts in predicted:
            stored, refused = _write(db, chunk, drafts, user_id)
            labels += stored
            dropped += refused
            views += len(chunk)
            rate = views / (time.perf_counter() - start)
            if not report(views / max(total, 1), f"views {views}/{total}, {rate:.1f} views/s"):
                raise Cancelled(f"cancelled after {views} of {total} views")
    seconds = time.perf_counter() - start
    return {
        "views": views,
        "labels": labels,
        "labels_dropped": dropped,  # drafts the label checks refused (e.g. a self-crossing outline), each logged
        "seconds": round(seconds, 2),
        "views_per_s": round(views / seconds, 1) if seconds else None,
    }


def brand_maps(
    db: Database, blobs: BlobStore, dataset_id: int, model_id: int, out: Path, report: Report
) -> dict[str, Any]:
    """Write the brand-name segmenter's class maps into ``out`` at ``prediction_map_path(scene, index)``, the
    one path template ``textpnp eval segmentation --pred`` reads (0 background, else the product's 1-based
    catalog position), for every view with a colour image."""
    with db.read_session() as session:
        get_dataset(session, dataset_id)
        net = load_net(session, blobs, model_id, ModelKind.brandname)
        catalog = {slug: i + 1 for i, slug in enumerate(session.scalars(select(Product.slug).order_by(Product.id)))}
        unknown = [c for c in net.config.classes if c not in catalog]
        if unknown:
            raise InvalidInput("model_id", f"the model's classes {unknown} are not in the catalog")
        rows = session.execute(
            select(View.id, Scene.name, View.index, View.colour_blob)
            .join(Scene, Scene.id == View.scene_id)
            .where(Scene.dataset_id == dataset_id, View.colour_blob.is_not(None))
            .order_by(View.id)
        ).all()
    for n, (_, scene, index, digest) in enumerate(rows):
        colour = decode_colour(blobs.get(str(digest)))
        classes = class_map(segment_brandnames(net, colour), colour.shape[:2], catalog)
        target = out / prediction_map_path(scene, index)
        target.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(target), classes)
        if not report((n + 1) / len(rows), f"views {n + 1}/{len(rows)}"):
            raise Cancelled()
    return {"views": len(rows), "out": str(out)}
