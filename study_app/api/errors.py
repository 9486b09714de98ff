"""Errors mapped to HTTP once, and the error answers every route declares in the OpenAPI spec.

A value that passed validation but that the database cannot hold (an id beyond 64 bits, a NUL
character in a form field on PostgreSQL, a string that is not valid Unicode) is the client's
problem: 422 naming it, never a 500 with a stack trace. A unique constraint that a concurrent
request won is a 409.
"""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy.exc import DataError, IntegrityError, StatementError

log = logging.getLogger(__name__)


class ErrorOut(BaseModel):
    """Every error answer: ``detail`` names the problem (a list of them for 422 validation)."""

    detail: str | list[dict[str, object]]


_ERROR = {"model": ErrorOut}
# Any route may answer these: the edge middleware (400/413/422), the login and CSRF checks
# (401/403), unknown ids (404), steps out of order and races (409), throttled logins (429).
COMMON_ERROR_RESPONSES: dict[int | str, dict[str, object]] = {
    400: {**_ERROR, "description": "malformed request (not JSON, NUL in the URL, bad Host)"},
    401: {**_ERROR, "description": "not logged in"},
    403: {**_ERROR, "description": "analyst, missing CSRF token, or another link's token"},
    404: {**_ERROR, "description": "unknown id or link"},
    409: {**_ERROR, "description": "conflicts with the current state"},
    413: {**_ERROR, "description": "request body too large"},
    422: {**_ERROR, "description": "a value in the request is not acceptable"},
    429: {**_ERROR, "description": "too many login attempts: wait (Retry-After)"},
}

NOT_STORABLE = (
    "a value in the request cannot be stored: a number out of range, a NUL character, "
    "or text that is not valid Unicode"
)


def _not_storable(_request: Request, exc: Exception) -> JSONResponse:
    log.info("refused a value the database cannot hold: %s", type(exc).__name__)
    return JSONResponse(status_code=422, content={"detail": NOT_STORABLE})


def _statement_error(request: Request, exc: Exception) -> JSONResponse:
    # SQLAlchemy wraps errors raised while binding parameters (SQLite's OverflowError for a
    # too-large integer, an encoding error) in a StatementError.
    original = getattr(exc, "orig", None)
    if isinstance(original, OverflowError | UnicodeError | ValueError) or isinstance(
        exc, DataError
    ):
        return _not_storable(request, exc)
    raise exc


def _conflict(_request: Request, exc: Exception) -> JSONResponse:
    log.info("unique or foreign key constraint refused a write: %s", exc)
    return JSONResponse(
        status_code=409,
        content={"detail": "the request conflicts with stored data (changed meanwhile?)"},
    )


def install_error_handlers(app: FastAPI) -> None:
    """Map database-level refusals of client values to 4xx answers."""
    app.add_exception_handler(DataError, _not_storable)
    app.add_exception_handler(OverflowError, _not_storable)
    app.add_exception_handler(UnicodeError, _not_storable)
    app.add_exception_handler(IntegrityError, _conflict)
    app.add_exception_handler(StatementError, _statement_error)
