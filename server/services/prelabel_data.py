"""What the pre-labeller reads from the catalog: labelled views to train on, unlabelled views to pre-label.

A view is *labelled* for a kind when it holds at least one usable label of that kind: accepted by a reviewer, or
synthetic and not rejected (rendered labels are exact). A view is *unlabelled* for a kind when it holds no label
of that kind at all, whatever its status, so a re-run never stacks drafts and a rejected draft is not redone.
"""

from __future__ import annotations

from collections import defaultdict, deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, TypeVar

import cv2
import numpy as np
from numpy.typing import NDArray
from sqlalchemy import and_, exists, or_, select
from sqlalchemy.orm import Session

from labeling.vocabulary import LabelKind, LabelSource, LabelStatus, ViewStatus
from server.blobs import BlobStore
from server.db.models import Label, Product, Scene, SceneObject, View
from server.services.errors import InvalidInput

USABLE = or_(
    Label.status == LabelStatus.accepted,
    and_(Label.source == LabelSource.synthetic, Label.status != LabelStatus.rejected),
)


@dataclass(frozen=True)
class TargetLabel:
    id: int
    kind: LabelKind
    product: str | None
    polygon: list[list[list[float]]]
    meets_criterion: bool
    reading_deg: float | None = None  # brand names: the direction the text reads (see labeling.criteria)
    visible_fraction: float | None = None


@dataclass
class ViewRef:
    """A view's identity, size and blobs, the objects of its scene, and (for training) its usable labels."""

    id: int
    scene_id: int
    width: int
    height: int
    colour_blob: str
    depth_blob: str | None
    objects: list[tuple[int, int]] = field(default_factory=list)  # (instance, product id) of the scene
    labels: list[TargetLabel] = field(default_factory=list)


def _refs(session: Session, condition: Any) -> list[ViewRef]:
    rows = session.execute(
        select(View.id, View.scene_id, View.width, View.height, View.colour_blob, View.depth_blob)
        .where(condition, View.status == ViewStatus.ok, View.colour_blob.is_not(None))
        .order_by(View.id)
    ).all()
    refs = [ViewRef(r[0], r[1], r[2], r[3], str(r[4]), r[5]) for r in rows]
    scenes = {r.scene_id for r in refs}
    objects: dict[int, list[tuple[int, int]]] = defaultdict(list)
    for scene_id, instance, product_id in session.execute(
        select(SceneObject.scene_id, SceneObject.instance, SceneObject.product_id)
        .where(SceneObject.scene_id.in_(scenes))
        .order_by(SceneObject.scene_id, SceneObject.instance)
    ):
        objects[scene_id].append((instance, product_id))
    for ref in refs:
        ref.objects = objects.get(ref.scene_id, [])
    return refs


def labelled_views(session: Session, dataset_id: int, kinds: Sequence[LabelKind]) -> list[ViewRef]:
    """Views of the dataset with usable labels of any of ``kinds``, each with those labels."""
    has = exists().where(Label.view_id == View.id, Label.kind.in_(kinds), USABLE)
    refs = _refs(session, and_(View.scene_id.in_(select(Scene.id).where(Scene.dataset_id == dataset_id)), has))
    by_id = {r.id: r for r in refs}
    slugs = dict(session.execute(select(Product.id, Product.slug)).all())
    for row in session.execute(
        select(
            Label.view_id,
            Label.id,
            Label.kind,
            Label.product_id,
            Label.polygon,
            Label.meets_criterion,
            Label.reading_deg,
            Label.visible_fraction,
        )
        .where(Label.view_id.in_(by_id), Label.kind.in_(kinds), USABLE)
        .order_by(Label.id)
    ):
        by_id[row[0]].labels.append(
            TargetLabel(row[1], row[2], slugs.get(row[3]) if row[3] else None, row[4], bool(row[5]), row[6], row[7])
        )
    return refs


def unlabelled_views(session: Session, dataset_id: int, kind: LabelKind, limit: int | None = None) -> list[ViewRef]:
    """Views of the dataset holding no label of ``kind`` (the ones a pre-labelling run fills)."""
    has = exists().where(Label.view_id == View.id, Label.kind == kind)
    refs = _refs(session, and_(View.scene_id.in_(select(Scene.id).where(Scene.dataset_id == dataset_id)), ~has))
    return refs[:limit] if limit is not None else refs


def decode_colour(data: bytes, field_name: str = "colour") -> NDArray[np.uint8]:
    """RGB ``uint8`` ``(H, W, 3)`` from PNG or JPEG bytes."""
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InvalidInput(field_name, "is not a decodable image")
    return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)


def decode_depth(data: bytes) -> NDArray[np.uint16]:
    """``uint16`` depth in mm ``(H, W)`` from a 16-bit PNG."""
    depth = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if depth is None or depth.ndim != 2:
        raise InvalidInput("depth", "is not a single-channel depth image")
    return np.asarray(depth, dtype=np.uint16)


A = TypeVar("A")
B = TypeVar("B")
Loaded = tuple[ViewRef, NDArray[np.uint8], NDArray[np.uint16] | None]


def prefetch(fn: Callable[[A], B], items: Sequence[A], threads: int = 2) -> Iterator[B]:
    """``fn`` over ``items`` in ``threads`` threads, in order, at most a bounded window ahead of the consumer."""
    window = 8 * threads
    with ThreadPoolExecutor(max_workers=threads) as pool:
        pending: deque[Future[B]] = deque()
        for item in items:
            pending.append(pool.submit(fn, item))
            if len(pending) >= window:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def load_view(blobs: BlobStore, ref: ViewRef, with_depth: bool) -> Loaded:
    colour = decode_colour(blobs.get(ref.colour_blob))
    depth = decode_depth(blobs.get(ref.depth_blob)) if with_depth and ref.depth_blob else None
    return ref, colour, depth


def load_images(blobs: BlobStore, refs: Sequence[ViewRef], with_depth: bool, threads: int = 2) -> Iterator[Loaded]:
    """Decode the views' images in threads (OpenCV releases the GIL), in order."""
    return prefetch(lambda ref: load_view(blobs, ref, with_depth), refs, threads)
