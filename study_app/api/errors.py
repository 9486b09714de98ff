"""Database outages mapped to HTTP once: 503 with ``Retry-After``, never a 500 or a hang.

A PostgreSQL server that restarts, a connection dropped under a request, a pool with no free
connection within its timeout, or SQLite still locked after its busy timeout: the request in
flight cannot be served, but nothing half-written stays (the request's transaction is rolled
back with its session) and the next request gets a fresh connection (``pool_pre_ping``). The
tablet's page keeps its answers queued and sends them again, the dashboard shows the message.
"""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from sqlalchemy import exc as sa_exc

logger = logging.getLogger(__name__)

RETRY_AFTER_S = 2
UNAVAILABLE_ERRORS: tuple[type[Exception], ...] = (
    sa_exc.OperationalError,  # server gone, connection reset, SQLite "database is locked"
    sa_exc.InterfaceError,  # the driver's connection was closed under us
    sa_exc.TimeoutError,  # no pooled connection free within the pool timeout
    sa_exc.DisconnectionError,
)


def _unavailable(request: Request, error: Exception) -> JSONResponse:
    logger.warning(
        "database unavailable during %s %s: %s",
        request.method,
        request.url.path,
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
    """Answer database outages with 503 on every route."""
    for error_type in UNAVAILABLE_ERRORS:
        app.add_exception_handler(error_type, _unavailable)  # type: ignore[arg-type]
