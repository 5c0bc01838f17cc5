"""The benchmark service's own refusals, before anything is rendered or written."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select

from server.blobs import BlobStore
from server.db.engine import Database
from server.db.models import Dataset, User
from server.services.benchmark import build_benchmark
from server.services.errors import InvalidInput


@pytest.mark.parametrize(("field", "kwargs"), [("workers", {"workers": 0}), ("scale", {"scale": 0.0})])
def test_a_build_with_a_bad_setting_names_it_and_writes_nothing(
    database: Database, blobs: BlobStore, admin_user: User, field: str, kwargs: dict[str, float]
) -> None:
    with database.write_session() as session, pytest.raises(InvalidInput) as raised:
        build_benchmark(session, blobs, "bench", session.merge(admin_user), **kwargs)  # type: ignore[arg-type]
    assert raised.value.field == field
    with database.read_session() as session:
        assert session.scalar(select(func.count()).select_from(Dataset)) == 0
