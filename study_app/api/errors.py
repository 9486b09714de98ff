"""Errors mapped to HTTP statuses in one place, and the error answers every route declares.

The services raise their own error types; `install_error_handlers` maps each to a status once
(no try/except ladders in the routes), and `status_of` gives the dashboard's form posts the
same mapping so a refused form shows the same sentence as the JSON API.

A value that passed validation but that the database cannot hold (an id beyond 64 bits, a NUL
character in a form field on PostgreSQL, a string that is not valid Unicode) is the client's
problem: 422 naming it, never a 500 with a stack trace. A unique constraint that a concurrent
request won is a 409. A database outage is a 503 with Retry-After.
"""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel
from sqlalchemy import exc as sa_exc
from sqlalchemy.exc import DataError, IntegrityError, StatementError
from starlette.exceptions import HTTPException as StarletteHTTPException

from study_app.api.log_redaction import redacted
from study_app.services import flags, participants
from study_app.services import questionnaire as questionnaires
from study_app.services.robot_link import RobotUnavailableError
from study_app.services.sessions.errors import NotFoundError, StepRefusedError

log = logging.getLogger(__name__)

# Most specific first: the first matching type decides.
STATUS_OF: tuple[tuple[type[Exception], int], ...] = (
    (StepRefusedError, 409),
    (NotFoundError, 404),
    (participants.DuplicateCodeError, 409),
    (participants.ParticipantNotFoundError, 404),
    (participants.ParticipantStateError, 409),
    (participants.ParticipantError, 422),
    (questionnaires.InterviewTargetNotFoundError, 404),
    (questionnaires.InterviewNoteError, 422),
    (flags.FlagError, 404),
    (flags.FlagNoteError, 422),
    (RobotUnavailableError, 502),
)
HANDLED = tuple(kind for kind, _status in STATUS_OF)


def status_of(exc: Exception) -> int | None:
    """The HTTP status of a domain error, or None for an error that is a bug."""
    for kind, status in STATUS_OF:
        if isinstance(exc, kind):
            return status
    return None


def detail_of(exc: Exception) -> str:
    text = str(exc)
    if isinstance(exc, RobotUnavailableError):
        return f"robot: {text}"
    return text


async def _handle(_request: Request, exc: Exception) -> JSONResponse:
    status = status_of(exc)
    assert status is not None  # only registered for the types above
    return JSONResponse({"detail": detail_of(exc)}, status_code=status)


class ErrorOut(BaseModel):
    """Every error answer: ``detail`` names the problem (a list of them for 422 validation)."""

    detail: str | list[dict[str, object]]


_ERROR = {"model": ErrorOut}
# Any route may answer these: the edge middleware (400/413/422), the login and CSRF checks
# (401/403), unknown ids (404), steps out of order and races (409), throttled logins (429),
# a database outage (503).
COMMON_ERROR_RESPONSES: dict[int | str, dict[str, object]] = {
    400: {**_ERROR, "description": "malformed request (not JSON, NUL in the URL, bad Host)"},
    401: {**_ERROR, "description": "not logged in"},
    403: {**_ERROR, "description": "analyst, missing CSRF token, or another link's token"},
    404: {**_ERROR, "description": "unknown id or link"},
    409: {**_ERROR, "description": "conflicts with the current state"},
    413: {**_ERROR, "description": "request body too large"},
    422: {**_ERROR, "description": "a value in the request is not acceptable"},
    429: {**_ERROR, "description": "too many login attempts: wait (Retry-After)"},
    503: {**_ERROR, "description": "the database is not reachable right now (Retry-After)"},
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


# Database outages: 503 with Retry-After, never a 500 or a hang. A PostgreSQL server that
# restarts, a connection dropped under a request, a pool with no free connection within its
# timeout, or SQLite still locked after its busy timeout: the request in flight cannot be served,
# but nothing half-written stays (its transaction is rolled back with its session) and the next
# request gets a fresh connection (``pool_pre_ping``). The tablet's page keeps its answers
# queued and sends them again; the dashboard shows the message.
RETRY_AFTER_S = 2
UNAVAILABLE_ERRORS: tuple[type[Exception], ...] = (
    sa_exc.OperationalError,  # server gone, connection reset, SQLite "database is locked"
    sa_exc.InterfaceError,  # the driver's connection was closed under us
    sa_exc.TimeoutError,  # no pooled connection free within the pool timeout
    sa_exc.DisconnectionError,
)


def _unavailable(request: Request, error: Exception) -> JSONResponse:
    log.warning(
        "database unavailable during %s %s: %s",
        request.method,
        redacted(request.url.path),  # a questionnaire's path carries its token
        type(error).__name__,
    )
    return JSONResponse(
        status_code=503,
        content={
            "detail": "the database is not reachable right now; nothing was saved by this "
            f"request, try again in {RETRY_AFTER_S} s",
            "error": type(error).__name__,
        },
        headers={"Retry-After": str(RETRY_AFTER_S)},
    )


def install_error_handlers(app: FastAPI) -> None:
    """Domain errors to their statuses, refused client values to 4xx, database outages to 503."""
    for kind, _status in STATUS_OF:
        app.add_exception_handler(kind, _handle)
    app.add_exception_handler(DataError, _not_storable)
    app.add_exception_handler(OverflowError, _not_storable)
    app.add_exception_handler(UnicodeError, _not_storable)
    app.add_exception_handler(IntegrityError, _conflict)
    app.add_exception_handler(StatementError, _statement_error)
    # Registered for the exact classes, so they win over StatementError (their base class).
    for error_type in UNAVAILABLE_ERRORS:
        app.add_exception_handler(error_type, _unavailable)
    app.add_exception_handler(StarletteHTTPException, _http_error)


# Paths whose errors stay JSON (the API) or are answered by their own pages (participants).
_NOT_DASHBOARD = ("/api/", "/q/", "/static/")


def _wants_page(request: Request) -> bool:
    path = request.url.path
    accepts = request.headers.get("accept", "")
    return not path.startswith(_NOT_DASHBOARD) and "text/html" in accepts


def _back_of(request: Request) -> str | None:
    """The page the browser came from, if it is one of ours (its path only)."""
    from urllib.parse import urlsplit

    referer = urlsplit(request.headers.get("referer", ""))
    if referer.netloc and referer.netloc != request.url.netloc:
        return None
    path = referer.path
    return path if path.startswith("/") and not path.startswith("//") else None


async def _http_error(request: Request, exc: Exception) -> Response:
    """A dashboard page's error as a page (an analyst pressing a changing link sees words and
    a way back, not a JSON 403); the API keeps its JSON answers."""
    assert isinstance(exc, StarletteHTTPException)
    if exc.status_code < 400 or not _wants_page(request):
        return await http_exception_handler(request, exc)
    from study_app.api._render import render

    user = getattr(request.state, "user", None)
    analyst = exc.status_code == 403 and getattr(user, "role", None) == "analyst"
    message = (
        "Your account is an analyst's: it reads everything but changes nothing. Ask an "
        "experimenter to do this."
        if analyst
        else str(exc.detail)
    )
    response = render(
        request,
        "error.html",
        {"nav": "", "status": exc.status_code, "message": message, "back": _back_of(request)},
        status_code=exc.status_code,
    )
    for name, value in (exc.headers or {}).items():
        response.headers[name] = value
    return response
