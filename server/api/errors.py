"""Map service errors and request validation failures to HTTP answers that name the field and the problem."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from sqlalchemy.exc import DataError, OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException

from server.db.engine import DatabaseBusy
from server.schemas.common import ConflictBody, ErrorBody
from server.services.errors import (
    Conflict,
    InvalidInput,
    NotFound,
    PermissionDenied,
    ServiceError,
    TooManyRequests,
    Unauthenticated,
)

STATUS = {
    InvalidInput: 422,
    NotFound: 404,
    Conflict: 409,
    PermissionDenied: 403,
    Unauthenticated: 401,
    TooManyRequests: 429,
}

DOCUMENTED: dict[int | str, dict[str, Any]] = {
    400: {"model": ErrorBody, "description": "Malformed JSON"},
    401: {"model": ErrorBody, "description": "Not authenticated"},
    403: {"model": ErrorBody, "description": "The user's role does not allow this"},
    404: {"model": ErrorBody, "description": "An id in the path does not exist"},
    409: {"model": ConflictBody, "description": "Stale revision or taken name; `current` holds the winning state"},
    413: {"model": ErrorBody, "description": "Request body over TEXTPNP_MAX_UPLOAD_MB"},
    422: {"model": ErrorBody, "description": "Invalid input; `errors` names each field and problem"},
}


OUT_OF_RANGE = "a number in the request is beyond what the database stores (ids and counts fit in 32 bits)"


def field_path(loc: tuple[Any, ...] | list[Any]) -> str:
    """``("body", "polygon", 0, 1)`` → ``polygon[0][1]``; query and path parameters keep their name."""
    parts = list(loc)
    if parts and parts[0] in ("body", "query", "path", "form", "header", "cookie"):
        parts = parts[1:]
    out = ""
    for part in parts:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "body"


# Pydantic prefixes what a validator's ValueError / AssertionError says; the client needs only the message.
_PYTHON_PREFIXES = ("Value error, ", "Assertion failed, ")


def clean_message(message: str) -> str:
    for prefix in _PYTHON_PREFIXES:
        if message.startswith(prefix):
            return message[len(prefix) :]
    return message


def error_list(errors: list[Any]) -> list[dict[str, str]]:
    out = []
    for err in errors:
        if err.get("type") == "json_invalid":
            message = f"malformed JSON ({err.get('ctx', {}).get('error', 'cannot be parsed')})"
            out.append({"field": "body", "message": message})
            continue
        out.append({"field": field_path(err.get("loc", ())), "message": clean_message(str(err.get("msg", "invalid")))})
    return out


def body(message: str, errors: list[dict[str, str]] | None = None, **extra: Any) -> dict[str, Any]:
    return {"detail": message, "errors": errors or [], **extra}


def validation_response(errors: list[dict[str, str]]) -> JSONResponse:
    detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors)
    status = 400 if any(e["field"] == "body" and e["message"].startswith("malformed JSON") for e in errors) else 422
    return JSONResponse(body(detail, errors), status_code=status)


def install(app: FastAPI) -> None:
    @app.exception_handler(ServiceError)
    async def _service_error(_request: Request, exc: ServiceError) -> JSONResponse:
        status = next((code for cls, code in STATUS.items() if isinstance(exc, cls)), 400)
        errors: list[dict[str, str]] = []
        extra: dict[str, Any] = {}
        if isinstance(exc, InvalidInput):
            errors = [{"field": exc.field, "message": exc.field_message}]
        if isinstance(exc, Conflict):
            if exc.field:
                errors = [{"field": exc.field, "message": exc.message}]
            extra["current"] = jsonable_encoder(exc.current)
        headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
        if isinstance(exc, TooManyRequests):
            headers = {"Retry-After": str(exc.retry_after_s)}
        return JSONResponse(body(exc.message, errors, **extra), status_code=status, headers=headers)

    @app.exception_handler(RequestValidationError)
    async def _request_invalid(_request: Request, exc: RequestValidationError) -> JSONResponse:
        return validation_response(error_list(list(exc.errors())))

    @app.exception_handler(ValidationError)
    async def _model_invalid(_request: Request, exc: ValidationError) -> JSONResponse:
        return validation_response(error_list(list(exc.errors())))

    # A number the database cannot hold (an id, offset, instance or index past 64 bits on SQLite, 32 on
    # PostgreSQL's integer columns) never names a stored row: the request is out of range, not a server error.
    @app.exception_handler(OverflowError)
    async def _overflow(_request: Request, exc: OverflowError) -> JSONResponse:
        return JSONResponse(body(OUT_OF_RANGE, [{"field": "number", "message": OUT_OF_RANGE}]), status_code=422)

    @app.exception_handler(DataError)
    async def _data_error(_request: Request, exc: DataError) -> JSONResponse:
        if "out of range" not in str(exc.orig):
            raise exc
        return JSONResponse(body(OUT_OF_RANGE, [{"field": "number", "message": OUT_OF_RANGE}]), status_code=422)

    # SQLite's write lock waited for past its busy timeout, in this process (our queue) or behind another
    # process (SQLite's own "database is locked"): the request changed nothing and may be sent again.
    @app.exception_handler(DatabaseBusy)
    async def _busy(_request: Request, exc: DatabaseBusy) -> JSONResponse:
        return JSONResponse(body(str(exc)), status_code=503, headers={"Retry-After": "1"})

    @app.exception_handler(OperationalError)
    async def _locked(_request: Request, exc: OperationalError) -> JSONResponse:
        if "database is locked" not in str(exc.orig):
            raise exc
        message = "the database is busy: another process held its write lock too long; try again"
        return JSONResponse(body(message), status_code=503, headers={"Retry-After": "1"})

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(_request: Request, exc: StarletteHTTPException) -> JSONResponse:
        return JSONResponse(body(str(exc.detail)), status_code=exc.status_code, headers=exc.headers)
