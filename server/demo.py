"""The demo of ``textpnp demo``: the 20 built-in products and a small synthetic dataset rendered from them."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from server.blobs import BlobStore
from server.db.enums import Role
from server.db.models import User
from server.schemas.users import UserCreate, UserUpdate
from server.services.product_assets import install_demo_catalog
from server.services.security import new_password
from server.services.synthetic import GenerateReport, generate
from server.services.users import create_user, issue_api_token, update_user
from synth.generate import GenerateRequest

DEMO_DATASET = "demo"
DEMO_REQUEST = GenerateRequest(DEMO_DATASET, scenes=3, views=8, objects=3, augment=False, seed=7)


def ensure_admin(session: Session, name: str = "admin") -> tuple[str, str]:
    """Create the demo admin, or give an existing one a fresh password; returns (password, API token)."""
    user = session.scalar(select(User).where(User.name == name))
    if user is None:
        created = create_user(session, UserCreate(name=name, role=Role.admin))
        return created.password, created.token
    password = new_password()
    update_user(session, user.id, UserUpdate(password=password, active=True))
    return password, issue_api_token(session, user, "demo")


def build_demo(session: Session, blobs: BlobStore, request: GenerateRequest = DEMO_REQUEST) -> GenerateReport:
    """Install the demo products and render the demo scenes; a second run finds them there and adds nothing."""
    admin = session.scalar(select(User).where(User.role == Role.admin).order_by(User.id))
    if admin is None:
        raise RuntimeError("create an admin before building the demo")
    install_demo_catalog(session, blobs)
    return generate(session, blobs, request, admin)
