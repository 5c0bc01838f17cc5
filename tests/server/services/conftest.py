from __future__ import annotations

import pytest
from sqlalchemy import select

from labeling.vocabulary import ProductShape
from server.db.engine import Database
from server.db.models import User
from server.schemas.products import ProductCreate
from server.services.products import create_product


@pytest.fixture
def products(database: Database, tokens: object) -> list[str]:
    """Two products, aurora and borealis, in catalog order."""
    with database.write_session() as session:
        for slug in ("aurora", "borealis"):
            create_product(
                session,
                ProductCreate(
                    slug=slug,
                    shape=ProductShape.box,
                    brand_text=slug.upper(),
                    size_mm={"width": 1, "depth": 1, "height": 1},
                ),
            )
    return ["aurora", "borealis"]


@pytest.fixture
def admin_user(database: Database, tokens: object) -> User:
    with database.read_session() as session:
        user = session.scalar(select(User).where(User.name == "admin"))
        assert user is not None
        session.expunge(user)
        return user
