"""Click-to-segment on a stored view: the proposal is returned, not stored; the editor adds it as a draft."""

from __future__ import annotations

import math

from sqlalchemy.orm import Session

from labeling.click import propose
from labeling.geometry import polygon_area
from labeling.masks import mask_polygon
from server.blobs import BlobStore
from server.schemas.prelabel import ClickIn, ClickOut
from server.services.errors import InvalidInput
from server.services.prelabel_data import decode_colour, decode_depth
from server.services.views import get_view

TOLERANCE_PX = 1.0


def click_segment(session: Session, blobs: BlobStore, view_id: int, click: ClickIn) -> ClickOut:
    """The outline of the object under ``click`` (px) in the view, from RGB-D components or GrabCut."""
    view = get_view(session, view_id)
    for name, value, size in (("x", click.x, view.width), ("y", click.y, view.height)):
        if not math.isfinite(value) or not 0 <= value < size:
            raise InvalidInput(name, f"must lie inside the view, in [0, {size}) px; got {value}")
    if view.colour_blob is None:
        raise InvalidInput("view_id", f"view {view_id} has no colour image")
    colour = decode_colour(blobs.get(view.colour_blob))
    depth = decode_depth(blobs.get(view.depth_blob)) if view.depth_blob else None
    proposal = propose(colour, depth, (view.fx, view.fy, view.cx, view.cy), int(click.x), int(click.y))
    parts = mask_polygon(proposal.mask, TOLERANCE_PX, min_area_px=4.0)
    if not parts:
        raise InvalidInput("x", "no object found under the click")
    largest = max(parts, key=lambda p: polygon_area([p]))
    return ClickOut(polygon=[[[x, y] for x, y in largest]], method=proposal.method, area_px=polygon_area([largest]))
