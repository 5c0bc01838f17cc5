"""Review of whole views by reviewers."""

from __future__ import annotations

from sqlalchemy import update
from sqlalchemy.orm import Session

from server.db.enums import ReviewStatus, Role
from server.db.models import User, View
from server.schemas.views import ReviewIn
from server.services.errors import Conflict
from server.services.labels import accept_drafts, label_set
from server.services.users import require_role
from server.services.views import get_view


def review_view(session: Session, view_id: int, user: User, data: ReviewIn) -> View:
    """Accept or reject a view with a comment (reviewer role); accepting also accepts its draft labels.

    ``data.labels_revision`` is the label set the reviewer looked at: if it changed since, nothing is reviewed
    and :class:`Conflict` carries the current set (compare-and-set on the view's row).
    """
    require_role(user, Role.reviewer, "reviewing a view")
    view = get_view(session, view_id)
    if data.status is ReviewStatus.accepted:
        accept_drafts(session, view, user, expected=data.labels_revision)  # bumps the set: drafts change
        stmt = update(View).where(View.id == view_id)
    else:
        stmt = update(View).where(View.id == view_id, View.labels_revision == data.labels_revision)
    values = {"review_status": data.status, "review_comment": data.comment, "reviewed_by_id": user.id}
    if session.execute(stmt.values(**values)).rowcount == 0:  # type: ignore[attr-defined]
        session.rollback()
        current = get_view(session, view_id)
        raise Conflict(
            f"view {view_id}'s labels are at revision {current.labels_revision}, not {data.labels_revision}",
            current=label_set(session, view_id),
        )
    session.commit()
    session.refresh(view)
    return view
