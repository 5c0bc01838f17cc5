"""The rows behind the label service: a label's derived geometry, the checks of a new or changed label, its
history entries and its API shape. No transactions here; ``server.services.labels`` owns them."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from typing import Any, Protocol

from sqlalchemy import select
from sqlalchemy.orm import Session

from labeling.criteria import guess_reading_deg, meets_brandname_criterion, wrap_reading
from labeling.geometry import Parts, polygon_area, polygon_bbox, polygon_rotated_rect
from labeling.vocabulary import LabelKind, LabelStatus
from server.db.enums import HistoryAction, Role
from server.db.models import Label, LabelRevision, Product, User
from server.schemas.labels import LabelFields, LabelOut
from server.services.errors import InvalidInput, PermissionDenied
from server.services.users import has_role
from server.services.validation import checked_polygon

SNAPSHOT_FIELDS = (
    "kind",
    "product_id",
    "instance",
    "polygon",
    "source",
    "status",
    "visible_fraction",
    "score",
    "reading_deg",
    "reading_guessed",
)
# What a label says, as opposed to its review: an annotator's change to one of these sends an accepted label back
CONTENT_FIELDS = frozenset({"kind", "product_id", "instance", "polygon", "visible_fraction", "reading_deg"})
REVIEW_STATUSES = frozenset({LabelStatus.accepted, LabelStatus.rejected})


def now() -> datetime:
    return datetime.now(UTC)


def geometry_fields(
    kind: LabelKind, parts: Parts, visible_fraction: float | None, reading_deg: float | None
) -> dict[str, Any]:
    """Area (px²), bbox, long-side angle (deg), near-square flag, and for brand names the reading direction and
    the criterion of a polygon.

    A brand name given without ``reading_deg`` (degrees in (-180, 180], counter-clockwise from +x, y up) gets
    one guessed from its long side, flagged ``reading_guessed``; other kinds have no reading direction and no
    criterion to fail (``meets_criterion`` true).
    """
    rect = polygon_rotated_rect(parts)
    guessed, reading, meets = False, None, True
    if kind is LabelKind.brandname:
        guessed = reading_deg is None
        reading = guess_reading_deg(rect.angle_deg) if reading_deg is None else wrap_reading(reading_deg)
        meets = meets_brandname_criterion(reading, visible_fraction)
    return {
        "area_px": polygon_area(parts),
        "bbox": polygon_bbox(parts),
        "angle_deg": rect.angle_deg,
        "near_square": rect.near_square,
        "meets_criterion": meets,
        "reading_deg": reading,
        "reading_guessed": guessed,
    }


def check_reading(kind: LabelKind, reading_deg: float | None, field: str) -> None:
    if reading_deg is not None and kind is not LabelKind.brandname:
        raise InvalidInput(field, f"only brand names have a reading direction, not a label of kind {kind.value}")


def check_status(user: User, status: LabelStatus, field: str) -> None:
    if status in REVIEW_STATUSES and not has_role(user, Role.reviewer):
        raise PermissionDenied(f"{field}: setting a label to {status.value} needs the reviewer role")


def check_products(session: Session, items: Sequence[tuple[str, int | None]]) -> None:
    wanted = {pid for _, pid in items if pid is not None}
    if not wanted:
        return
    known = set(session.scalars(select(Product.id).where(Product.id.in_(wanted))))
    for field, pid in items:
        if pid is not None and pid not in known:
            raise InvalidInput(field, f"product {pid} does not exist")


def _snapshot(label: Any) -> dict[str, Any]:
    data = {name: getattr(label, name) for name in SNAPSHOT_FIELDS}
    for name in ("kind", "source", "status"):
        data[name] = data[name].value
    return data


def history_row(
    label: Any, action: HistoryAction, user: User, changed: Iterable[str], revision: int | None = None
) -> dict[str, Any]:
    """The history entry of ``label`` (a ``Label`` or a row of its columns) as it now is, at ``revision`` (default:
    the label's): the column values of a ``label_revisions`` row."""
    return {
        "label_id": label.id,
        "view_id": label.view_id,
        "revision": label.revision if revision is None else revision,
        "action": action,
        "author_id": user.id,
        "changed": sorted(changed),
        "data": _snapshot(label),
        "at": now(),
    }


def record(session: Session, label: Label, action: HistoryAction, user: User, changed: Iterable[str]) -> None:
    session.add(LabelRevision(**history_row(label, action, user, changed)))


def checked(data: LabelFields, width: int, height: int, user: User, field: str) -> tuple[Parts, dict[str, Any]]:
    """A new label's polygon checked against a width × height px image, its status against the user's role,
    and the geometry stored with it."""
    parts = checked_polygon(data.polygon, width, height, f"{field}polygon")
    check_status(user, data.status, f"{field}status")
    check_reading(data.kind, data.reading_deg, f"{field}reading_deg")
    return parts, geometry_fields(data.kind, parts, data.visible_fraction, data.reading_deg)


class ViewSize(Protocol):
    """What a label's checks and rows need of its view: a ``View``, or a row of its id, width and height."""

    @property
    def id(self) -> int: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...


def build_label(view: ViewSize, data: LabelFields, user: User, field: str) -> Label:
    return label_row(view, data, user, *checked(data, view.width, view.height, user, field))


def label_row(view: ViewSize, data: LabelFields, user: User, parts: Parts, geometry: dict[str, Any]) -> Label:
    at = now()
    return Label(
        view_id=view.id,
        kind=data.kind,
        product_id=data.product_id,
        instance=data.instance,
        polygon=[[list(p) for p in part] for part in parts],
        source=data.source,
        status=data.status,
        visible_fraction=data.visible_fraction,
        score=data.score,
        author_id=user.id,
        revision=1,
        created_at=at,
        updated_at=at,
        **geometry,
    )


def label_changes(label: Any, view: ViewSize, values: dict[str, Any], user: User, field: str = "") -> dict[str, Any]:
    """The column values an update of ``label`` (a ``Label`` or a row of its columns) writes, with geometry
    recomputed when the polygon, kind, visible fraction or reading direction changes.

    A reading direction sent with the update (even the one stored) confirms it; without one, a confirmed reading
    stays and a guessed one is guessed again from the new long side. An annotator who changes what an accepted
    label says sends it back to review: its status returns to draft (recorded in its history like any change).
    """
    changes = {k: v for k, v in values.items() if v is not None or k in ("product_id", "visible_fraction", "score")}
    reading_given = "reading_deg" in values
    changes.pop("reading_deg", None)
    if "polygon" in changes:
        parts = checked_polygon(changes["polygon"], view.width, view.height, f"{field}polygon")
        changes["polygon"] = [[list(p) for p in part] for part in parts]
    if "status" in changes and changes["status"] != label.status:
        check_status(user, changes["status"], f"{field}status")
    changes = {k: v for k, v in changes.items() if getattr(label, k) != v}
    kind = changes.get("kind", label.kind)
    if reading_given:
        check_reading(kind, values["reading_deg"], f"{field}reading_deg")
    if reading_given or changes.keys() & {"polygon", "visible_fraction", "kind"}:
        parts = changes.get("polygon", label.polygon)
        visible = changes.get("visible_fraction", label.visible_fraction)
        reading = values["reading_deg"] if reading_given else None if label.reading_guessed else label.reading_deg
        derived = geometry_fields(kind, parts, visible, reading)
        changes.update({k: v for k, v in derived.items() if getattr(label, k) != v})
    if (
        label.status is LabelStatus.accepted
        and "status" not in changes
        and changes.keys() & CONTENT_FIELDS
        and not has_role(user, Role.reviewer)
    ):
        changes["status"] = LabelStatus.draft
    return changes


def user_names(session: Session, ids: Iterable[int | None]) -> dict[int, str]:
    wanted = {i for i in ids if i is not None}
    if not wanted:
        return {}
    return dict(session.execute(select(User.id, User.name).where(User.id.in_(wanted))).all())


def labels_out(session: Session, labels: Sequence[Any], names: dict[int, str] | None = None) -> list[LabelOut]:
    """Shape stored labels (``Label`` objects or rows of its columns) for the API, their authors' names read
    unless ``names`` (user id → name) holds them. They were validated on the way in, so they are not validated
    again (a view of 3,000 polygons would spend a quarter of a second on it)."""
    if names is None:
        names = user_names(session, (label.author_id for label in labels))
    return [
        LabelOut.model_construct(
            id=label.id,
            view_id=label.view_id,
            kind=label.kind,
            product_id=label.product_id,
            instance=label.instance,
            polygon=label.polygon,
            source=label.source,
            status=label.status,
            area=label.area_px,
            bbox=label.bbox,
            angle_deg=label.angle_deg,
            near_square=label.near_square,
            visible_fraction=label.visible_fraction,
            meets_criterion=label.meets_criterion,
            reading_deg=label.reading_deg,
            reading_guessed=label.reading_guessed,
            score=label.score,
            author=names.get(label.author_id) if label.author_id is not None else None,
            revision=label.revision,
            created_at=label.created_at,
            updated_at=label.updated_at,
        )
        for label in labels
    ]
