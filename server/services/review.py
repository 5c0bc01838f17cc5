"""Review of whole views by reviewers."""

from __future__ import annotations

from sqlalchemy.orm import Session

from server.db.enums import ReviewStatus, Role
from server.db.models import User, View
from server.schemas.views import ReviewIn
from server.services.labels import accept_drafts
from server.services.users import require_role
from server.services.views import get_view


def review_view(session: Session, view_id: int, user: User, data: ReviewIn) -> View:
    """Accept or reject a view with a comment (reviewer role); accepting also accepts its draft labels."""
    require_role(user, Role.reviewer, "reviewing a view")
    view = get_view(session, view_id)
    view.review_status = data.status
    view.review_comment = data.comment
    view.reviewed_by_id = user.id
    if data.status is ReviewStatus.accepted:
        accept_drafts(session, view, user)
    session.commit()
    session.refresh(view)
    return view
