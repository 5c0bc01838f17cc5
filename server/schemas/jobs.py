"""Job schemas."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import Field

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
    worker: str | None = Field(description="The job worker running (or that last ran) it: host:pid:role.")
    heartbeat_at: datetime | None = Field(description="The worker's last sign of life while the job runs.")
    started_at: datetime | None
    attempts: int = Field(description="Claims by a worker: above 1 when it resumed after a worker died.")
