"""Translate the pure validators' errors into :class:`InvalidInput`."""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any

from sqlalchemy.orm import Session

from labeling.geometry import GeometryError, Parts, validate_polygon
from labeling.transforms import TransformError, validate_transform
from server.images import ImageError
from server.services.errors import InvalidInput
from server.settings import get_settings

_checked_first = threading.local()


@contextmanager
def polygons_checked_first(session: Session, polygons: Iterable[Any]) -> Iterator[None]:
    """Check ``polygons`` (as the request sent them) before the write transaction, not inside it.

    The transaction that authentication began is ended first on SQLite: a write session holds the database's
    write lock from its first statement, and checking a label of thousands of vertices takes tens of
    milliseconds that every other writer would wait. On PostgreSQL it goes on: a transaction that has only read
    holds no lock, and ending it would cost a COMMIT, a BEGIN and a connection checkout's ping. Each polygon is
    checked whole except against its image's size (unknown until the view is read); inside the block,
    :func:`checked_polygon` finishes a polygon checked here with the bounds alone. A polygon that fails here is
    checked again inside, which names the field as the service knows it. Per thread: a sync route and its
    service run in one.
    """
    if session.get_bind().dialect.name == "sqlite":
        session.commit()
    limits = get_settings()
    memo: dict[int, tuple[object, Parts, float, float]] = {}
    for raw in polygons:
        if raw is None:
            continue
        try:
            parts = validate_polygon(
                raw,
                math.inf,
                math.inf,
                "polygon",
                limits.max_polygon_vertices,
                limits.max_label_parts,
            )
        except GeometryError:
            continue
        memo[id(raw)] = (
            raw,
            parts,
            max(x for part in parts for x, _ in part),
            max(y for part in parts for _, y in part),
        )
    _checked_first.memo = memo
    try:
        yield
    finally:
        _checked_first.memo = {}


def checked_polygon(raw: Any, width: int, height: int, field: str = "polygon") -> Parts:
    """A label's polygon checked against its image and the service's limits (``TEXTPNP_MAX_POLYGON_VERTICES``,
    ``TEXTPNP_MAX_LABEL_PARTS``): one label must not cost the server seconds and gigabytes."""
    memo: dict[int, tuple[object, Parts, float, float]] | None = getattr(_checked_first, "memo", None)
    hit = memo.get(id(raw)) if memo else None
    if hit is not None and hit[0] is raw and hit[2] <= width and hit[3] <= height:
        return hit[1]  # checked by polygons_checked_first; inside the image too (no coordinate is below 0)
    limits = get_settings()
    try:
        return validate_polygon(raw, width, height, field, limits.max_polygon_vertices, limits.max_label_parts)
    except GeometryError as exc:
        raise InvalidInput(exc.field, exc.message) from None


def checked_transform(raw: Any, field: str) -> list[list[float]] | None:
    if raw is None:
        return None
    try:
        return validate_transform(raw, field)
    except TransformError as exc:
        raise InvalidInput(exc.field, exc.message) from None


def image_error(exc: ImageError) -> InvalidInput:
    return InvalidInput(exc.field, exc.message)
