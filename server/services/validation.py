"""Translate the pure validators' errors into :class:`InvalidInput`."""

from __future__ import annotations

from typing import Any

from labeling.geometry import GeometryError, Parts, validate_polygon
from labeling.transforms import TransformError, validate_transform
from server.images import ImageError
from server.services.errors import InvalidInput
from server.settings import get_settings


def checked_polygon(raw: Any, width: int, height: int, field: str = "polygon") -> Parts:
    """A label's polygon checked against its image and the service's limits (``TEXTPNP_MAX_POLYGON_VERTICES``,
    ``TEXTPNP_MAX_LABEL_PARTS``): one label must not cost the server seconds and gigabytes."""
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
