"""Users, API tokens and browser sessions."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from server.db.enums import ROLE_RANK, Role, TokenKind
from server.db.models import AuthToken, LoginFailure, User
from server.schemas.users import UserCreate, UserUpdate
from server.services.errors import Conflict, PermissionDenied, TooManyRequests, Unauthenticated
from server.services.queries import get_or_404, paginate
from server.services.security import hash_password, hash_token, new_password, new_token, verify_password


@dataclass(frozen=True)
class CreatedUser:
    user: User
    token: str
    password: str


def has_role(user: User, role: Role) -> bool:
    """True if ``user`` has ``role`` or a higher one (annotator < reviewer < admin)."""
    return ROLE_RANK[user.role] >= ROLE_RANK[role]


def require_role(user: User, role: Role, action: str) -> None:
    if not has_role(user, role):
        raise PermissionDenied(f"{action} needs the {role.value} role; {user.name} is {user.role.value}")


def _issue_token(session: Session, user: User, kind: TokenKind, label: str, ttl: timedelta | None) -> str:
    token = new_token()
    expires = datetime.now(UTC) + ttl if ttl is not None else None
    session.add(AuthToken(user_id=user.id, kind=kind, token_hash=hash_token(token), label=label, expires_at=expires))
    return token


def create_user(session: Session, data: UserCreate) -> CreatedUser:
    """Create a user with a password (generated when not given) and a first API token."""
    if session.scalar(select(User.id).where(User.name == data.name)) is not None:
        raise Conflict(f"a user named {data.name!r} already exists", field="name")
    password = data.password or new_password()
    user = User(name=data.name, role=data.role, password_hash=hash_password(password), active=True)
    session.add(user)
    session.flush()
    token = _issue_token(session, user, TokenKind.api, "created with the user", None)
    session.commit()
    return CreatedUser(user=user, token=token, password=password)


def update_user(session: Session, user_id: int, data: UserUpdate, keep_token: str | None = None) -> User:
    """Change a user's role, activity or password. A new password ends the user's browser sessions (but the one
    of ``keep_token``, the session making the change): whoever knew the old one is logged out everywhere."""
    user = get_or_404(session, User, user_id, "user")
    if data.role is not None:
        user.role = data.role
    if data.active is not None:
        user.active = data.active
        if not data.active:
            session.execute(delete(AuthToken).where(AuthToken.user_id == user.id))
    if data.password is not None:
        user.password_hash = hash_password(data.password)
        ended = delete(AuthToken).where(AuthToken.user_id == user.id, AuthToken.kind == TokenKind.session)
        if keep_token is not None:
            ended = ended.where(AuthToken.token_hash != hash_token(keep_token))
        session.execute(ended)
    session.commit()
    return user


def list_users(session: Session, offset: int, limit: int) -> tuple[list[User], int]:
    return paginate(session, select(User).order_by(User.id), offset, limit)


def issue_api_token(session: Session, user: User, label: str = "") -> str:
    token = _issue_token(session, user, TokenKind.api, label, None)
    session.commit()
    return token


# Checked against when the name is unknown, so that an unknown user costs the same scrypt time as a known one
# (the answer's timing must not tell which names exist).
_DUMMY_HASH = hash_password(new_password())


@dataclass(frozen=True)
class LoginLimits:
    """At most ``per_user`` failed logins for one name and ``per_address`` from one address in ``window``."""

    per_user: int = 10
    per_address: int = 50
    window: timedelta = timedelta(minutes=15)


def login(
    session: Session,
    name: str,
    password: str,
    ttl: timedelta,
    address: str = "",
    limits: LoginLimits = LoginLimits(),
) -> str:
    """Check a name and password and open a browser session; returns the session secret.

    Failed logins are counted per name and per client ``address`` over ``limits.window``; past a limit every
    try is refused with :class:`TooManyRequests` (its ``retry_after_s``), right or wrong, until old failures
    age out. A success clears the name's failures.
    """
    now = datetime.now(UTC)
    keys = {f"user:{name}"[:200]: limits.per_user, f"addr:{address}"[:200]: limits.per_address}
    since = now - limits.window
    for key, limit in keys.items():
        recent = list(
            session.scalars(
                select(LoginFailure.at)
                .where(LoginFailure.key == key, LoginFailure.at >= since)
                .order_by(LoginFailure.at)
            )
        )
        if len(recent) >= limit:
            oldest = recent[-limit] if recent[-limit].tzinfo else recent[-limit].replace(tzinfo=UTC)
            retry = max(1, int((oldest + limits.window - now).total_seconds()) + 1)
            session.rollback()
            what = "this user" if key.startswith("user:") else "this address"
            raise TooManyRequests(f"too many failed logins for {what}: try again in {retry} s", retry)
    user = session.scalar(select(User).where(User.name == name))
    ok = verify_password(password, user.password_hash if user is not None else _DUMMY_HASH)
    if user is None or not user.active or not ok:
        session.add_all(LoginFailure(key=key, at=now) for key in keys)
        session.commit()
        raise Unauthenticated("wrong user name or password")
    session.execute(delete(LoginFailure).where(LoginFailure.key == f"user:{name}"[:200]))
    token = _issue_token(session, user, TokenKind.session, "browser login", ttl)
    session.commit()
    return token


def logout(session: Session, token: str) -> None:
    session.execute(delete(AuthToken).where(AuthToken.token_hash == hash_token(token)))
    session.commit()


def user_for_token(session: Session, token: str) -> User | None:
    """The active user behind an API token or session secret, or None when it is unknown or expired."""
    row = session.scalar(select(AuthToken).where(AuthToken.token_hash == hash_token(token)))
    if row is None or not row.user.active:
        return None
    if row.expires_at is not None:
        expires = row.expires_at if row.expires_at.tzinfo else row.expires_at.replace(tzinfo=UTC)
        if expires < datetime.now(UTC):
            return None
    return row.user
