"""Polygon labels: create, update, delete, save a view's changes or its whole set, accept drafts, history.

Every write goes through compare-and-set: the view's ``labels_revision`` first (``UPDATE views … WHERE
labels_revision = :seen`` where the writer says what it saw), then each label's ``revision`` (``UPDATE labels …
WHERE revision = :seen``). A writer that lost gets a :class:`Conflict` carrying the current state and nothing of
its write is applied. Every writer locks the view's row before any label's, so on PostgreSQL two writers never
wait on each other crosswise (no deadlock), and on SQLite writers queue on ``BEGIN IMMEDIATE``.

An annotator's change to an accepted view sends it back to review (the view's review is reset; an accepted label
whose content changes returns to draft, see :func:`label_rows.label_changes`); reviewers' edits keep both.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any, NamedTuple

from sqlalchemy import Select, Table, and_, bindparam, case, delete, insert, select, update
from sqlalchemy.orm import Session
from sqlalchemy.sql.dml import ReturningUpdate

from labeling.vocabulary import LabelKind, LabelSource, LabelStatus
from server.db.enums import HistoryAction, ReviewStatus, Role
from server.db.models import Label, LabelRevision, User, View
from server.schemas.labels import (
    LabelChanges,
    LabelCreate,
    LabelFields,
    LabelHistoryEntry,
    LabelSetChanged,
    LabelSetOut,
    LabelSetReplace,
    LabelUpdate,
)
from server.services.errors import Conflict, InvalidInput, NotFound
from server.services.label_rows import (
    SNAPSHOT_FIELDS,
    build_label,
    check_products,
    checked,
    history_row,
    label_changes,
    label_row,
    now,
    record,
    user_names,
)
from server.services.label_rows import labels_out as labels_out  # the routes shape labels through here
from server.services.queries import get_or_404, paginate
from server.services.users import has_role

LABELS: Table = Label.__table__  # type: ignore[assignment]
VIEWS: Table = View.__table__  # type: ignore[assignment]
REVISIONS: Table = LabelRevision.__table__  # type: ignore[assignment]
USERS: Table = User.__table__  # type: ignore[assignment]


def _resets_review(user: User | None) -> bool:
    """Whether a change by ``user`` to an accepted view sends it back to review (not a reviewer's)."""
    return user is not None and not has_role(user, Role.reviewer)


def _bump_values(c: Any, resets_review: bool) -> dict[str, Any]:
    """The SET of a view's label-set revision bump (``c``: the ``View`` entity or its table's columns), resetting
    an accepted view's review with ``resets_review``."""
    values: dict[str, Any] = {"labels_revision": c.labels_revision + 1}
    if resets_review:
        accepted = c.review_status == ReviewStatus.accepted
        values["review_status"] = case((accepted, ReviewStatus.unreviewed), else_=c.review_status)
        values["reviewed_by_id"] = case((accepted, None), else_=c.reviewed_by_id)
    return values


def _bump_view(session: Session, view_id: int, user: User | None = None, expected: int | None = None) -> int:
    """Increase a view's label-set revision, locking its row; with ``expected``, only if it still is that (else
    0). A change by ``user`` without the reviewer role to an accepted view resets its review. ORM-enabled: a view
    loaded in the session follows. One statement."""
    stmt = update(View).where(View.id == view_id)
    if expected is not None:
        stmt = stmt.where(View.labels_revision == expected)
    stmt = stmt.values(**_bump_values(View, _resets_review(user))).returning(View.labels_revision)
    return int(session.execute(stmt).scalar_one_or_none() or 0)


# The autosave's statements, built once on the tables with bound parameters: building an expression and its cache
# key per request cost about as much CPU as running it. No ORM work either (no entity, no identity map).
_SAVE_LABELS = (
    select(*LABELS.c, USERS.c.name.label("author_name"))
    .outerjoin(USERS, USERS.c.id == LABELS.c.author_id)
    .where(LABELS.c.view_id == bindparam("view_id"), LABELS.c.id.in_(bindparam("ids", expanding=True)))
)
# The SET clause comes from the parameters' column names (the label's changes)
_SAVE_UPDATE = (
    update(LABELS)
    .where(LABELS.c.id == bindparam("label_id"), LABELS.c.revision == bindparam("seen"))
    .returning(*LABELS.c)
)
_SAVE_DELETE = delete(LABELS).where(LABELS.c.id == bindparam("label_id"), LABELS.c.revision == bindparam("seen"))
_SAVE_HISTORY = insert(REVISIONS)


@functools.cache
def _save_bump(resets_review: bool) -> ReturningUpdate[tuple[int, int, int, int]]:
    """:func:`_bump_view` for the autosave (parameters ``view_id``, ``seen``), answering the view's id, size and
    new revision."""
    c = VIEWS.c
    return (
        update(VIEWS)
        .where(c.id == bindparam("view_id"), c.labels_revision == bindparam("seen"))
        .values(**_bump_values(c, resets_review))
        .returning(c.id, c.width, c.height, c.labels_revision)
    )


class _Bumped(NamedTuple):
    id: int
    width: int
    height: int
    labels_revision: int


_BUMPED = ("id", "width", "height", "labels_revision")
_LOGGED = ("action", "author_id", "changed", "data", "at")


@functools.cache
def _pg_save_bump_and_read(resets_review: bool) -> Select[Any]:
    """PostgreSQL: :func:`_save_bump` and :data:`_SAVE_LABELS` in one statement (the bump a data-modifying CTE):
    a row per label read, or one without a label, each with the view as ``bumped_*``; none when the revision is
    stale. The SELECT sees the labels as the statement began; a writer that committed meanwhile bumped the
    revision, so the bump then matches nothing (every label writer bumps it)."""
    bumped = _save_bump(resets_review).cte("bumped")
    on = and_(LABELS.c.view_id == bumped.c.id, LABELS.c.id.in_(bindparam("ids", expanding=True)))
    return select(
        *(bumped.c[name].label(f"bumped_{name}") for name in _BUMPED), *LABELS.c, USERS.c.name.label("author_name")
    ).select_from(bumped.outerjoin(LABELS, on).outerjoin(USERS, USERS.c.id == LABELS.c.author_id))


@functools.cache
def _pg_save_update_logged(columns: tuple[str, ...]) -> Select[Any]:
    """PostgreSQL: a label's :data:`_SAVE_UPDATE` of ``columns`` (parameters ``set_*``) and its history entry's
    INSERT (parameters ``history_*``) in one statement; the entry is inserted only when the update matched."""
    c, h = LABELS.c, REVISIONS.c
    written = (
        update(LABELS)
        .where(c.id == bindparam("label_id"), c.revision == bindparam("seen"))
        .values({name: bindparam(f"set_{name}", type_=c[name].type) for name in columns})
        .returning(*c)
        .cte("written")
    )
    entry = select(
        written.c.id,
        written.c.view_id,
        written.c.revision,
        *(bindparam(f"history_{n}", type_=h[n].type) for n in _LOGGED),
    )
    logged = insert(REVISIONS).from_select(["label_id", "view_id", "revision", *_LOGGED], entry).cte("logged")
    return select(*written.c).add_cte(logged)


def _stale_view(session: Session, view_id: int, expected: int | None) -> NotFound | Conflict:
    """Why a view's revision bump matched nothing: it does not exist, or a :class:`Conflict` with the current set
    when ``expected`` is stale. Rolls back."""
    current = session.get(View, view_id)
    session.rollback()
    if current is None:
        return NotFound("view", view_id)
    return Conflict(
        f"view {view_id}'s labels are at revision {current.labels_revision}, not {expected}",
        current=label_set(session, view_id),
    )


def _locked_view(session: Session, view_id: int, user: User, expected: int | None = None) -> int:
    """:func:`_bump_view` that raises :func:`_stale_view`'s error."""
    revision = _bump_view(session, view_id, user, expected)
    if revision == 0:
        raise _stale_view(session, view_id, expected)
    return revision


def _conflict_label(session: Session, label_id: int, message: str) -> Conflict:
    session.rollback()
    current = session.get(Label, label_id)
    return Conflict(message, current=labels_out(session, [current])[0] if current is not None else None)


def _apply(session: Session, label: Label, changes: dict[str, Any], user: User, expected_revision: int) -> bool:
    """Compare-and-set one label update; False when another writer got there first."""
    changed_fields = [k for k in changes if k in SNAPSHOT_FIELDS]
    values = {**changes, "revision": expected_revision + 1, "updated_at": now()}
    stmt = update(Label).where(Label.id == label.id, Label.revision == expected_revision).values(**values)
    # RETURNING the row refreshes the loaded label in the same round trip (no SELECT after the UPDATE)
    updated = session.execute(stmt.returning(Label), execution_options={"populate_existing": True}).scalar_one_or_none()
    if updated is None:
        return False
    record(session, label, HistoryAction.update, user, changed_fields)
    return True


def _delete(session: Session, label: Label, user: User, expected_revision: int) -> bool:
    """Compare-and-set one deletion: the history entry gets the next revision, which no other writer can take."""
    result = session.execute(
        update(Label)
        .where(Label.id == label.id, Label.revision == expected_revision)
        .values(revision=expected_revision + 1, updated_at=now())
    )
    if result.rowcount == 0:  # type: ignore[attr-defined]
        return False
    session.refresh(label)
    record(session, label, HistoryAction.delete, user, [])
    session.delete(label)
    return True


def _new_label(session: Session, view: View, data: LabelFields, user: User, field: str) -> Label:
    label = build_label(view, data, user, field)
    session.add(label)
    session.flush()
    record(session, label, HistoryAction.create, user, SNAPSHOT_FIELDS)
    return label


# ---------- ingest: generators, importers, the pre-labeller (inside the caller's transaction) ----------


def add_label(session: Session, view: View, data: LabelFields, user: User, field: str = "") -> Label:
    """Add a label to ``view`` inside the caller's transaction (importers, generators); no commit."""
    label = _new_label(session, view, data, user, field)
    _bump_view(session, view.id, user)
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
    good, problems = [], []
    for i, item in enumerate(data):
        try:
            good.append((item, *checked(item, size[0], size[1], user, f"labels[{i}].")))
        except InvalidInput as exc:
            problems.append(exc)
    labels = [label_row(view, item, user, parts, geometry) for view in views for item, parts, geometry in good]
    if labels:
        session.add_all(labels)
        session.flush()
        for label in labels:
            record(session, label, HistoryAction.create, user, SNAPSHOT_FIELDS)
        for view in views:
            _bump_view(session, view.id, user)
    return labels, problems


# ---------- edits from the API and the editor (each one transaction) ----------


def create_label(session: Session, data: LabelCreate, user: User) -> tuple[Label, int]:
    """Create one label; returns it with the view's new label-set revision."""
    view = session.get(View, data.view_id)
    if view is None:
        raise InvalidInput("view_id", f"view {data.view_id} does not exist")
    check_products(session, [("product_id", data.product_id)])
    view_revision = _locked_view(session, view.id, user)
    label = _new_label(session, view, data, user, "")
    session.commit()
    return label, view_revision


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
        check_products(session, [("product_id", values["product_id"])])
    changes = label_changes(label, view, values, user)
    if not changes:
        return label, view.labels_revision
    view_revision = _locked_view(session, view.id, user)
    if not _apply(session, label, changes, user, data.revision):
        raise _conflict_label(session, label_id, f"label {label_id} was changed by someone else")
    session.commit()
    return label, view_revision


def delete_label(session: Session, label_id: int, user: User, revision: int | None = None) -> int:
    """Delete a label (its history stays readable) if it is still at ``revision`` (default: the revision read
    now, so that of two concurrent deletions only one is recorded)."""
    label = get_or_404(session, Label, label_id, "label")
    seen = label.revision if revision is None else revision
    if label.revision != seen:
        raise _conflict_label(session, label_id, f"label {label_id} is at revision {label.revision}, not {seen}")
    view_revision = _locked_view(session, label.view_id, user)
    if not _delete(session, label, user, seen):
        raise _conflict_label(session, label_id, f"label {label_id} was changed or deleted by someone else")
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
    _locked_view(session, view_id, user, expected=data.labels_revision)
    existing = {label.id: label for label in session.scalars(select(Label).where(Label.view_id == view_id))}
    check_products(session, [(f"labels[{i}].product_id", item.product_id) for i, item in enumerate(data.labels)])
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
        changes = label_changes(label, view, item.model_dump(exclude={"id"}, exclude_unset=True), user, prefix)
        if changes and not _apply(session, label, changes, user, label.revision):
            raise _conflict_label(session, label.id, f"label {label.id} was changed by someone else")
    for label_id, label in existing.items():
        if label_id not in kept and not _delete(session, label, user, label.revision):
            raise _conflict_label(session, label_id, f"label {label_id} was changed by someone else")
    session.commit()
    return label_set(session, view_id)


def save_label_changes(session: Session, view_id: int, data: LabelChanges, user: User) -> LabelSetChanged:
    """Apply what an editor changed since ``data.labels_revision`` (labels created, updated, deleted), in one
    transaction, and answer only those labels and the new revision.

    Only the changed labels are validated. Each update and deletion names the label's revision its author saw;
    a stale view or label revision raises :class:`Conflict` (with the view's current set) and applies nothing.

    The editor's autosave, every few seconds per annotator: plain statements on the tables built once (no ORM
    work for the labels it touches), the view's size read by the revision bump, the labels with their authors'
    names in one SELECT. For one label moved on SQLite: the bump, the SELECT, the label's UPDATE … RETURNING and
    its history entry's INSERT (all entries in one at the end). On PostgreSQL two statements: the bump with the
    SELECT, and the UPDATE with the INSERT (data-modifying CTEs; see :func:`_pg_save_bump_and_read`).
    """
    touched = [u.id for u in data.update] + [d.id for d in data.delete]
    pg = session.get_bind().dialect.name == "postgresql"
    view: Any
    if pg:
        stmt = _pg_save_bump_and_read(_resets_review(user))
        found = session.execute(stmt, {"view_id": view_id, "seen": data.labels_revision, "ids": touched}).all()
        if not found:
            raise _stale_view(session, view_id, data.labels_revision)
        view = _Bumped(*(getattr(found[0], f"bumped_{name}") for name in _BUMPED))
        rows = {r.id: r for r in found if r.id is not None}
    else:
        bump = _save_bump(_resets_review(user))
        view = session.execute(bump, {"view_id": view_id, "seen": data.labels_revision}).one_or_none()
        if view is None:
            raise _stale_view(session, view_id, data.labels_revision)
        rows = {}
        if touched:
            rows = {r.id: r for r in session.execute(_SAVE_LABELS, {"view_id": view_id, "ids": touched})}
    if len(set(touched)) != len(touched):
        raise InvalidInput("update", "a label may be updated or deleted once per save")
    check_products(
        session,
        [(f"create[{i}].product_id", c.product_id) for i, c in enumerate(data.create)]
        + [
            (f"update[{i}].product_id", u.product_id)
            for i, u in enumerate(data.update)
            if "product_id" in u.model_fields_set
        ],
    )

    def target(field: str, label_id: int, seen: int) -> Any:
        label = rows.get(label_id)
        if label is None:
            session.rollback()
            raise Conflict(
                f"{field}: label {label_id} is not a label of view {view_id} (deleted?)",
                current=label_set(session, view_id),
            )
        if label.revision != seen:
            session.rollback()
            raise Conflict(
                f"{field}: label {label_id} is at revision {label.revision}, not {seen}",
                current=label_set(session, view_id),
            )
        return label

    created = [build_label(view, item, user, f"create[{i}].") for i, item in enumerate(data.create)]
    if created:
        session.add_all(created)
        session.flush()
    history = [history_row(label, HistoryAction.create, user, SNAPSHOT_FIELDS) for label in created]
    updated = []
    for i, item in enumerate(data.update):
        label = target(f"update[{i}].id", item.id, item.revision)
        values = item.model_dump(exclude={"id", "revision"}, exclude_unset=True)
        changes = label_changes(label, view, values, user, f"update[{i}].")
        if changes:
            sets = {**changes, "revision": item.revision + 1, "updated_at": now()}
            changed = [k for k in changes if k in SNAPSHOT_FIELDS]
            if pg:
                # the entry is the row as it will be: as read (its revision matched) with the changes
                entry = history_row(SimpleNamespace(**{**label._mapping, **sets}), HistoryAction.update, user, changed)
                params = {f"set_{k}": v for k, v in sets.items()} | {f"history_{k}": entry[k] for k in _LOGGED}
                stmt = _pg_save_update_logged(tuple(sets))
                written = session.execute(stmt, {**params, "label_id": label.id, "seen": item.revision}).one_or_none()
            else:
                params = {**sets, "label_id": label.id, "seen": item.revision}
                written = session.execute(_SAVE_UPDATE, params).one_or_none()
                if written is not None:
                    history.append(history_row(written, HistoryAction.update, user, changed))
            if written is None:
                raise _conflict_label(session, label.id, f"label {label.id} was changed by someone else")
            label = written
        updated.append(label)
    deleted = []
    for i, gone in enumerate(data.delete):
        label = target(f"delete[{i}].id", gone.id, gone.revision)
        # The row is as read (its revision is): its history entry takes the next revision, which no other writer
        # can take, and the compare-and-set is the DELETE's own condition.
        removed = session.execute(_SAVE_DELETE, {"label_id": gone.id, "seen": gone.revision})
        if removed.rowcount == 0:  # type: ignore[attr-defined]
            raise _conflict_label(session, label.id, f"label {label.id} was changed by someone else")
        history.append(history_row(label, HistoryAction.delete, user, [], revision=gone.revision + 1))
        deleted.append(gone.id)
    if history:
        session.execute(_SAVE_HISTORY, history)
    names = {r.author_id: r.author_name for r in rows.values() if r.author_id is not None and r.author_name is not None}
    names[user.id] = user.name  # the author of what it created
    out = labels_out(session, [*created, *updated], names)
    session.commit()
    return LabelSetChanged(
        view_id=view_id,
        labels_revision=view.labels_revision,
        created=out[: len(created)],
        updated=out[len(created) :],
        deleted=deleted,
    )


def accept_drafts(session: Session, view: View, user: User, expected: int | None = None) -> int:
    """Mark every draft label of ``view`` accepted (no commit); returns how many changed.

    With ``expected``, the label-set revision the reviewer saw: a set changed since raises :class:`Conflict`
    (nobody accepts a polygon they never saw). Each draft is accepted by compare-and-set on its revision.
    """
    drafts = list(session.scalars(select(Label).where(Label.view_id == view.id, Label.status == LabelStatus.draft)))
    if not drafts and expected is None:
        return 0
    _locked_view(session, view.id, user, expected)
    for label in drafts:
        if not _apply(session, label, {"status": LabelStatus.accepted}, user, label.revision):
            raise _conflict_label(session, label.id, f"label {label.id} was changed by someone else")
    return len(drafts)


def label_history(session: Session, label_id: int) -> list[LabelHistoryEntry]:
    """Every recorded revision of a label, oldest first, also after the label was deleted."""
    rows = list(
        session.scalars(select(LabelRevision).where(LabelRevision.label_id == label_id).order_by(LabelRevision.id))
    )
    if not rows:
        raise NotFound("label", label_id)
    names = user_names(session, (r.author_id for r in rows))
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
