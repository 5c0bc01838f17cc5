"""Users, API tokens and browser sessions."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

from sqlalchemy import bindparam, delete, select
from sqlalchemy.orm import Session

from server.db.enums import ROLE_RANK, Role, TokenKind
from server.db.models import AuthToken, LoginFailure, User
from server.schemas.users import UserCreate, UserUpdate
from server.services.errors import (
    Conflict,
    InvalidInput,
    NotFound,
    PermissionDenied,
    TooManyRequests,
    Unauthenticated,
)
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


def update_user(
    session: Session, user_id: int, data: UserUpdate, keep_token: str | None = None, actor: User | None = None
) -> User:
    """Change a user's role, activity or password. A new password ends the user's browser sessions (but the one
    of ``keep_token``, the session making the change): whoever knew the old one is logged out everywhere.

    An admin (``actor``) cannot deactivate or demote themselves: that would lock the last admin out for good."""
    user = get_or_404(session, User, user_id, "user")
    if actor is not None and actor.id == user.id:
        if data.active is False:
            raise InvalidInput("active", "you cannot deactivate yourself: another admin must")
        if data.role is not None and not has_role_value(data.role, actor.role):
            raise InvalidInput("role", f"you cannot lower your own role ({actor.role.value}): another admin must")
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


def has_role_value(role: Role, at_least: Role) -> bool:
    return ROLE_RANK[role] >= ROLE_RANK[at_least]


def list_users(session: Session, offset: int, limit: int) -> tuple[list[User], int]:
    return paginate(session, select(User).order_by(User.id), offset, limit)


def issue_api_token(session: Session, user: User, label: str = "", ttl: timedelta | None = None) -> str:
    """A new API token for ``user``, valid for ``ttl`` (forever when None); returns its secret."""
    token = _issue_token(session, user, TokenKind.api, label, ttl)
    session.commit()
    return token


def new_api_token(session: Session, user: User, label: str = "", ttl: timedelta | None = None) -> tuple[AuthToken, str]:
    """Like :func:`issue_api_token`, also returning the stored row (its id, times; never the secret)."""
    token = _issue_token(session, user, TokenKind.api, label, ttl)
    session.flush()
    row = session.scalars(select(AuthToken).where(AuthToken.token_hash == hash_token(token))).one()
    session.commit()
    return row, token


def list_api_tokens(session: Session, user_id: int) -> list[AuthToken]:
    """The API tokens of user ``user_id``, oldest first (browser sessions are not listed)."""
    get_or_404(session, User, user_id, "user")
    stmt = select(AuthToken).where(AuthToken.user_id == user_id, AuthToken.kind == TokenKind.api)
    return list(session.scalars(stmt.order_by(AuthToken.id)))


def revoke_api_token(session: Session, user_id: int, token_id: int) -> None:
    """Revoke one API token of user ``user_id``; a token of someone else is reported as missing (404), so that
    ids of other users' tokens cannot be probed."""
    row = session.get(AuthToken, token_id)
    if row is None or row.user_id != user_id or row.kind != TokenKind.api:
        raise NotFound("API token", token_id)
    session.delete(row)
    session.commit()


def is_expired(row: AuthToken, now: datetime | None = None) -> bool:
    if row.expires_at is None:
        return False
    expires = row.expires_at if row.expires_at.tzinfo else row.expires_at.replace(tzinfo=UTC)
    return expires <= (now or datetime.now(UTC))


# How finely ``last_used_at`` is kept: one write per token per 10 minutes at most, not one per request.
TOKEN_USE_RESOLUTION = timedelta(minutes=10)


def use_needs_recording(row: AuthToken, now: datetime) -> bool:
    if row.kind != TokenKind.api:
        return False
    last = row.last_used_at
    if last is None:
        return True
    last = last if last.tzinfo else last.replace(tzinfo=UTC)
    return now - last >= TOKEN_USE_RESOLUTION


def record_token_use(session: Session, token_id: int, now: datetime) -> None:
    """Store ``now`` as the token's last use (committed by the caller's session)."""
    row = session.get(AuthToken, token_id)
    if row is not None:
        row.last_used_at = now
        session.flush()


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
    # The password check is slow on purpose (scrypt, ~50 ms): end the transaction first, so that a flood of logins
    # does not hold SQLite's write lock (taken by a write session's first statement) while it hashes.
    stored_hash = user.password_hash if user is not None else _DUMMY_HASH
    session.commit()
    ok = verify_password(password, stored_hash)
    if user is None or not user.active or not ok:
        session.add_all(LoginFailure(key=key, at=now) for key in keys)
        session.execute(delete(LoginFailure).where(LoginFailure.at < since))  # aged out: nothing counts them
        session.commit()
        raise Unauthenticated("wrong user name or password")
    session.execute(delete(LoginFailure).where(LoginFailure.key == f"user:{name}"[:200]))
    token = _issue_token(session, user, TokenKind.session, "browser login", ttl)
    session.commit()
    return token


def logout(session: Session, token: str) -> None:
    session.execute(delete(AuthToken).where(AuthToken.token_hash == hash_token(token)))
    session.commit()


# Every authenticated request runs it: built once, not an expression and its cache key per request
_TOKEN_BY_HASH = select(AuthToken).where(AuthToken.token_hash == bindparam("token_hash"))


def token_row(session: Session, token: str) -> AuthToken:
    """The stored token or session of secret ``token`` (its user loaded with it, one statement);
    :class:`Unauthenticated` saying why when it is unknown (or revoked), expired, or its user deactivated."""
    row = session.scalar(_TOKEN_BY_HASH, {"token_hash": hash_token(token)})
    if row is None:
        raise Unauthenticated("Authorization: unknown or revoked token")
    if is_expired(row):
        assert row.expires_at is not None
        when = row.expires_at.strftime("%Y-%m-%d %H:%M UTC")
        what = "API token" if row.kind == TokenKind.api else "login session"
        raise Unauthenticated(f"Authorization: this {what} expired at {when}; get a new one")
    if not row.user.active:
        raise Unauthenticated("Authorization: this user is deactivated")
    return row


def user_for_token(session: Session, token: str) -> User | None:
    """The active user behind an API token or session secret, or None when it is unknown or expired."""
    try:
        return token_row(session, token).user
    except Unauthenticated:
        return None
