"""Job schemas."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from server.db.enums import JobStatus
from server.schemas.common import OrmModel


class JobOut(OrmModel):
    id: int
    kind: str
    status: JobStatus
    progress: float
    message: str
    params: dict[str, Any]
    result: dict[str, Any] | None
    cancel_requested: bool
    created_at: datetime
    updated_at: datetime
    finished_at: datetime | None
