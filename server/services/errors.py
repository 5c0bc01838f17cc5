"""Errors raised by service functions; the API layer maps them to HTTP status codes."""

from __future__ import annotations

from typing import Any


class ServiceError(Exception):
    """Base of every error a service reports to its caller."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class InvalidInput(ServiceError):
    """Bad input: ``field`` names where, ``message`` what is wrong (HTTP 422)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.field_message = message


class NotFound(ServiceError):
    """A resource addressed by id does not exist (HTTP 404)."""

    def __init__(self, resource: str, ident: object) -> None:
        super().__init__(f"{resource} {ident} does not exist")
        self.resource = resource
        self.ident = ident


class Conflict(ServiceError):
    """A stale revision or a taken unique name (HTTP 409); ``current`` is the state that won."""

    def __init__(self, message: str, current: Any = None, field: str | None = None) -> None:
        super().__init__(message)
        self.current = current
        self.field = field


class PermissionDenied(ServiceError):
    """The user's role does not allow this (HTTP 403)."""


class Unauthenticated(ServiceError):
    """No valid credentials (HTTP 401)."""


class TooManyRequests(ServiceError):
    """Throttled (HTTP 429): try again in ``retry_after_s`` seconds."""

    def __init__(self, message: str, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s


class Cancelled(ServiceError):
    """Long work stopped because its job's cancel was requested."""

    def __init__(self, message: str = "cancelled") -> None:
        super().__init__(message)
