"""Small helpers shared by the services' queries."""

from __future__ import annotations

from typing import Any, TypeVar

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from server.db.base import Base
from server.services.errors import NotFound

M = TypeVar("M", bound=Base)

MAX_PAGE = 1000


def paginate(session: Session, stmt: Select[Any], offset: int, limit: int) -> tuple[list[Any], int]:
    """Run ``stmt`` for one page and count all its rows (``offset`` ≥ 0, 1 ≤ ``limit`` ≤ 1000)."""
    count = session.scalar(select(func.count()).select_from(stmt.order_by(None).subquery())) or 0
    rows = list(session.scalars(stmt.offset(offset).limit(limit)))
    return rows, count


def get_or_404(session: Session, model: type[M], ident: int, resource: str) -> M:
    obj = session.get(model, ident)
    if obj is None:
        raise NotFound(resource, ident)
    return obj
