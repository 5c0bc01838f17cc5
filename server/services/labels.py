"""Polygon labels: create, update, delete, bulk replace of a view's set, history; revisions detect conflicts.

Every write bumps the label's ``revision`` and its view's ``labels_revision`` with compare-and-set UPDATEs, so
two writers that saw the same revision cannot both win, on SQLite or PostgreSQL, and the loser gets a
:class:`Conflict` carrying the current state.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from labeling.criteria import guess_reading_deg, meets_brandname_criterion, wrap_reading
from labeling.geometry import Parts, polygon_area, polygon_bbox, polygon_rotated_rect
from labeling.vocabulary import LabelKind, LabelSource, LabelStatus
from server.db.enums import HistoryAction, Role
from server.db.models import Label, LabelRevision, Product, User, View
from server.schemas.labels import (
    LabelCreate,
    LabelFields,
    LabelHistoryEntry,
    LabelOut,
    LabelSetOut,
    LabelSetReplace,
    LabelUpdate,
)
from server.services.errors import Conflict, InvalidInput, NotFound, PermissionDenied
from server.services.queries import get_or_404, paginate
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
REVIEW_STATUSES = frozenset({LabelStatus.accepted, LabelStatus.rejected})


def _now() -> datetime:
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


def _check_reading(kind: LabelKind, reading_deg: float | None, field: str) -> None:
    if reading_deg is not None and kind is not LabelKind.brandname:
        raise InvalidInput(field, f"only brand names have a reading direction, not a label of kind {kind.value}")


def _check_status(user: User, status: LabelStatus, field: str) -> None:
    if status in REVIEW_STATUSES and not has_role(user, Role.reviewer):
        raise PermissionDenied(f"{field}: setting a label to {status.value} needs the reviewer role")


def _check_products(session: Session, items: Sequence[tuple[str, int | None]]) -> None:
    wanted = {pid for _, pid in items if pid is not None}
    if not wanted:
        return
    known = set(session.scalars(select(Product.id).where(Product.id.in_(wanted))))
    for field, pid in items:
        if pid is not None and pid not in known:
            raise InvalidInput(field, f"product {pid} does not exist")


def _snapshot(label: Label) -> dict[str, Any]:
    data = {name: getattr(label, name) for name in SNAPSHOT_FIELDS}
    for name in ("kind", "source", "status"):
        data[name] = data[name].value
    return data


def _record(session: Session, label: Label, action: HistoryAction, user: User, changed: Iterable[str]) -> None:
    session.add(
        LabelRevision(
            label_id=label.id,
            view_id=label.view_id,
            revision=label.revision,
            action=action,
            author_id=user.id,
            changed=sorted(changed),
            data=_snapshot(label),
            at=_now(),
        )
    )


def _bump_view(session: Session, view_id: int, expected: int | None = None) -> int:
    """Increase a view's label-set revision; with ``expected``, only if it still is that (else 0)."""
    stmt = update(View).where(View.id == view_id).values(labels_revision=View.labels_revision + 1)
    if expected is not None:
        stmt = stmt.where(View.labels_revision == expected)
    if session.execute(stmt).rowcount == 0:  # type: ignore[attr-defined]
        return 0
    return int(session.scalar(select(View.labels_revision).where(View.id == view_id)) or 0)


def _checked(data: LabelFields, width: int, height: int, user: User, field: str) -> tuple[Parts, dict[str, Any]]:
    """A new label's polygon checked against a width × height px image, its status against the user's role,
    and the geometry stored with it."""
    parts = checked_polygon(data.polygon, width, height, f"{field}polygon")
    _check_status(user, data.status, f"{field}status")
    _check_reading(data.kind, data.reading_deg, f"{field}reading_deg")
    return parts, geometry_fields(data.kind, parts, data.visible_fraction, data.reading_deg)


def _build_label(view: View, data: LabelFields, user: User, field: str) -> Label:
    return _label_row(view, data, user, *_checked(data, view.width, view.height, user, field))


def _label_row(view: View, data: LabelFields, user: User, parts: Parts, geometry: dict[str, Any]) -> Label:
    now = _now()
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
        created_at=now,
        updated_at=now,
        **geometry,
    )


def _new_label(session: Session, view: View, data: LabelFields, user: User, field: str) -> Label:
    label = _build_label(view, data, user, field)
    session.add(label)
    session.flush()
    _record(session, label, HistoryAction.create, user, SNAPSHOT_FIELDS)
    return label


def add_label(session: Session, view: View, data: LabelFields, user: User, field: str = "") -> Label:
    """Add a label to ``view`` inside the caller's transaction (importers, generators); no commit."""
    label = _new_label(session, view, data, user, field)
    _bump_view(session, view.id)
    return label


def add_labels(
    session: Session, view: View, data: Sequence[LabelFields], user: User
) -> tuple[list[Label], list[InvalidInput]]:
    """Add many labels to ``view`` inside the caller's transaction (generators, pre-labeller): one flush and one
    label-set revision bump for all; no commit. A label that fails validation is left out and returned with
    its problem (field ``labels[i].…``), so the others still go in."""
    return add_shared_labels(session, [view], data, user)


def add_shared_labels(
    session: Session, views: Sequence[View], data: Sequence[LabelFields], user: User
) -> tuple[list[Label], list[InvalidInput]]:
    """:func:`add_labels` with the same labels on several views of one size (a rendered view and its augmented
    copies): each label is checked and its geometry computed once, then written to every view."""
    if not views:
        return [], []
    size = (views[0].width, views[0].height)
    if any((v.width, v.height) != size for v in views):
        raise InvalidInput("views", f"views sharing labels must have one size, {size[0]} × {size[1]} like the first")
    checked, problems = [], []
    for i, item in enumerate(data):
        try:
            checked.append((item, *_checked(item, size[0], size[1], user, f"labels[{i}].")))
        except InvalidInput as exc:
            problems.append(exc)
    labels = [_label_row(view, item, user, parts, geometry) for view in views for item, parts, geometry in checked]
    if labels:
        session.add_all(labels)
        session.flush()
        for label in labels:
            _record(session, label, HistoryAction.create, user, SNAPSHOT_FIELDS)
        for view in views:
            _bump_view(session, view.id)
    return labels, problems


def create_label(session: Session, data: LabelCreate, user: User) -> tuple[Label, int]:
    """Create one label; returns it with the view's new label-set revision."""
    view = session.get(View, data.view_id)
    if view is None:
        raise InvalidInput("view_id", f"view {data.view_id} does not exist")
    _check_products(session, [("product_id", data.product_id)])
    label = _new_label(session, view, data, user, "")
    view_revision = _bump_view(session, view.id)
    session.commit()
    return label, view_revision


def _changes(label: Label, view: View, values: dict[str, Any], user: User, field: str = "") -> dict[str, Any]:
    """The column values an update writes, with geometry recomputed when the polygon or kind changes.

    A reading direction sent with the update (even the one stored) confirms it; without one, a confirmed reading
    stays and a guessed one is guessed again from the new long side.
    """
    changes = {k: v for k, v in values.items() if v is not None or k in ("product_id", "visible_fraction", "score")}
    reading_given = "reading_deg" in values
    changes.pop("reading_deg", None)
    if "polygon" in changes:
        parts = checked_polygon(changes["polygon"], view.width, view.height, f"{field}polygon")
        changes["polygon"] = [[list(p) for p in part] for part in parts]
    if "status" in changes and changes["status"] != label.status:
        _check_status(user, changes["status"], f"{field}status")
    changes = {k: v for k, v in changes.items() if getattr(label, k) != v}
    kind = changes.get("kind", label.kind)
    if reading_given:
        _check_reading(kind, values["reading_deg"], f"{field}reading_deg")
    if reading_given or changes.keys() & {"polygon", "visible_fraction", "kind"}:
        parts = changes.get("polygon", label.polygon)
        visible = changes.get("visible_fraction", label.visible_fraction)
        reading = values["reading_deg"] if reading_given else None if label.reading_guessed else label.reading_deg
        derived = geometry_fields(kind, parts, visible, reading)
        changes.update({k: v for k, v in derived.items() if getattr(label, k) != v})
    return changes


def _apply(session: Session, label: Label, changes: dict[str, Any], user: User, expected_revision: int) -> bool:
    """Compare-and-set one label update; False when another writer got there first."""
    changed_fields = [k for k in changes if k in SNAPSHOT_FIELDS]
    values = {**changes, "revision": expected_revision + 1, "updated_at": _now()}
    result = session.execute(
        update(Label).where(Label.id == label.id, Label.revision == expected_revision).values(**values)
    )
    if result.rowcount == 0:  # type: ignore[attr-defined]
        return False
    session.refresh(label)
    _record(session, label, HistoryAction.update, user, changed_fields)
    return True


def _conflict_label(session: Session, label_id: int, message: str) -> Conflict:
    session.rollback()
    current = session.get(Label, label_id)
    return Conflict(message, current=labels_out(session, [current])[0] if current is not None else None)


def update_label(session: Session, label_id: int, data: LabelUpdate, user: User) -> tuple[Label, int]:
    """Apply a partial update made against ``data.revision``; a stale revision raises :class:`Conflict`."""
    label = get_or_404(session, Label, label_id, "label")
    if label.revision != data.revision:
        raise _conflict_label(
            session, label_id, f"label {label_id} is at revision {label.revision}, not {data.revision}"
        )
    view = session.get_one(View, label.view_id)
    values = data.model_dump(exclude={"revision"}, exclude_unset=True)
    if "product_id" in values:
        _check_products(session, [("product_id", values["product_id"])])
    changes = _changes(label, view, values, user)
    if not changes:
        return label, view.labels_revision
    if not _apply(session, label, changes, user, data.revision):
        raise _conflict_label(session, label_id, f"label {label_id} was changed by someone else")
    view_revision = _bump_view(session, view.id)
    session.commit()
    return label, view_revision


def delete_label(session: Session, label_id: int, user: User, revision: int | None = None) -> int:
    """Delete a label (its history stays readable); with ``revision``, only if it is still at it."""
    label = get_or_404(session, Label, label_id, "label")
    if revision is not None and label.revision != revision:
        raise _conflict_label(session, label_id, f"label {label_id} is at revision {label.revision}, not {revision}")
    view_id = label.view_id
    label.revision += 1
    _record(session, label, HistoryAction.delete, user, [])
    session.delete(label)
    view_revision = _bump_view(session, view_id)
    session.commit()
    return view_revision


def label_set(session: Session, view_id: int) -> LabelSetOut:
    view = get_or_404(session, View, view_id, "view")
    # Plain rows, not ORM objects: loading 3,000 polygons as entities costs more than the query.
    rows = session.execute(select(*Label.__table__.c).where(Label.view_id == view_id).order_by(Label.id)).all()
    data = labels_out(session, rows)
    return LabelSetOut(view_id=view_id, labels_revision=view.labels_revision, data=data, count=len(data))


def replace_label_set(session: Session, view_id: int, data: LabelSetReplace, user: User) -> LabelSetOut:
    """Make a view's labels exactly ``data.labels``, made against ``data.labels_revision``, in one transaction.

    Items with an id update that label, items without one create labels, labels left out are deleted.
    """
    view = get_or_404(session, View, view_id, "view")
    if _bump_view(session, view_id, expected=data.labels_revision) == 0:
        session.rollback()
        raise Conflict(
            f"view {view_id}'s labels are at revision {view.labels_revision}, not {data.labels_revision}",
            current=label_set(session, view_id),
        )
    existing = {label.id: label for label in session.scalars(select(Label).where(Label.view_id == view_id))}
    _check_products(session, [(f"labels[{i}].product_id", item.product_id) for i, item in enumerate(data.labels)])
    kept: set[int] = set()
    for i, item in enumerate(data.labels):
        prefix = f"labels[{i}]."
        if item.id is None:
            _new_label(session, view, item, user, prefix)
            continue
        label = existing.get(item.id)
        if label is None or item.id in kept:
            raise InvalidInput(f"{prefix}id", f"label {item.id} is not a label of view {view_id} (or appears twice)")
        kept.add(item.id)
        changes = _changes(label, view, item.model_dump(exclude={"id"}, exclude_unset=True), user, prefix)
        if changes and not _apply(session, label, changes, user, label.revision):
            raise _conflict_label(session, label.id, f"label {label.id} was changed by someone else")
    for label_id, label in existing.items():
        if label_id not in kept:
            label.revision += 1
            _record(session, label, HistoryAction.delete, user, [])
            session.delete(label)
    session.commit()
    return label_set(session, view_id)


def accept_drafts(session: Session, view: View, user: User) -> int:
    """Mark every draft label of ``view`` accepted (no commit); returns how many changed."""
    drafts = list(session.scalars(select(Label).where(Label.view_id == view.id, Label.status == LabelStatus.draft)))
    for label in drafts:
        label.status = LabelStatus.accepted
        label.revision += 1
        label.updated_at = _now()
        session.flush()
        _record(session, label, HistoryAction.update, user, ["status"])
    if drafts:
        _bump_view(session, view.id)
    return len(drafts)


def label_history(session: Session, label_id: int) -> list[LabelHistoryEntry]:
    """Every recorded revision of a label, oldest first, also after the label was deleted."""
    rows = list(
        session.scalars(select(LabelRevision).where(LabelRevision.label_id == label_id).order_by(LabelRevision.id))
    )
    if not rows:
        raise NotFound("label", label_id)
    names = _user_names(session, {r.author_id for r in rows})
    return [
        LabelHistoryEntry(
            revision=r.revision,
            action=r.action,
            author=names.get(r.author_id) if r.author_id is not None else None,
            changed=r.changed,
            data=r.data,
            at=r.at,
        )
        for r in rows
    ]


def list_labels(
    session: Session,
    offset: int,
    limit: int,
    *,
    view_id: int | None = None,
    kind: LabelKind | None = None,
    status: LabelStatus | None = None,
    source: LabelSource | None = None,
    product_id: int | None = None,
    reading_guessed: bool | None = None,
) -> tuple[list[Label], int]:
    """Labels, filtered; ``reading_guessed=True`` lists the brand names whose reading direction awaits a person."""
    stmt = select(Label).order_by(Label.id)
    if view_id is not None:
        stmt = stmt.where(Label.view_id == view_id)
    if kind is not None:
        stmt = stmt.where(Label.kind == kind)
    if status is not None:
        stmt = stmt.where(Label.status == status)
    if source is not None:
        stmt = stmt.where(Label.source == source)
    if product_id is not None:
        stmt = stmt.where(Label.product_id == product_id)
    if reading_guessed is not None:
        stmt = stmt.where(Label.reading_guessed.is_(reading_guessed))
    return paginate(session, stmt, offset, limit)


def get_label(session: Session, label_id: int) -> Label:
    return get_or_404(session, Label, label_id, "label")


def _user_names(session: Session, ids: Iterable[int | None]) -> dict[int, str]:
    wanted = {i for i in ids if i is not None}
    if not wanted:
        return {}
    return dict(session.execute(select(User.id, User.name).where(User.id.in_(wanted))).all())


def labels_out(session: Session, labels: Sequence[Any]) -> list[LabelOut]:
    """Shape stored labels (``Label`` objects or rows of its columns) for the API. They were validated on the
    way in, so they are not validated again (a view of 3,000 polygons would spend a quarter of a second on it)."""
    names = _user_names(session, (label.author_id for label in labels))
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
