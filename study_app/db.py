"""Database engine factory and the request-scoped session generator."""

from __future__ import annotations

import contextlib
import functools
import threading
import weakref
from collections.abc import Iterator
from datetime import UTC, datetime
from functools import lru_cache
from typing import Any, Literal

from fastapi import Request
from sqlalchemy import DateTime, event
from sqlalchemy.engine import Engine
from sqlmodel import Session, SQLModel, create_engine

from study_app.settings import get_settings


def _sqlite_pragmas(dbapi_connection: Any, _record: Any, *, synchronous: str = "FULL") -> None:
    # WAL lets the dashboard read while a task's telemetry is being written; SQLite leaves
    # foreign keys off unless asked on every connection. FULL: each commit waits for the disk
    # (NORMAL, for a throwaway database, may lose the last commits in a power cut).
    cursor = dbapi_connection.cursor()
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.execute("PRAGMA busy_timeout=5000")
    cursor.execute(f"PRAGMA synchronous={synchronous}")
    cursor.close()


def _sqlite_end_open_transaction(dbapi_connection: Any, _record: Any, _state: Any) -> None:
    # A COMMIT that fails (a deferred foreign key, a full disk) leaves SQLite's transaction
    # open, but SQLAlchemy counts it as ended and skips its rollback when the connection goes
    # back to the pool: the next request on that connection would see - and could commit - the
    # failed one's writes, and the open transaction would hold the write lock meanwhile.
    if dbapi_connection.in_transaction:
        dbapi_connection.rollback()


def _utc_on_load(target: Any, *_args: Any) -> None:
    # SQLite keeps no time zone: a timezone-aware column comes back naive. Every time is stored
    # in UTC, so say so on load; the API then writes "...+00:00" as its OpenAPI spec promises.
    for column in target.__table__.columns:
        if isinstance(column.type, DateTime) and column.type.timezone:
            value = target.__dict__.get(column.key)
            if isinstance(value, datetime) and value.tzinfo is None:
                target.__dict__[column.key] = value.replace(tzinfo=UTC)


event.listen(SQLModel, "load", _utc_on_load, propagate=True)
event.listen(SQLModel, "refresh", _utc_on_load, propagate=True)


# Requests run in anyio's worker threads (40 by default): a pool smaller than that makes threads
# queue on each other's connections (the pool timeout, 30 s by default, froze the server under
# load). ``pool_size`` stay open; up to ``max_overflow`` more are opened under load and closed
# again when returned. A request that still finds no connection within ``POOL_TIMEOUT_S`` fails
# with 503 (``study_app.api.errors``) instead of hanging the tablet.
DEFAULT_POOL_SIZE = 20
DEFAULT_MAX_OVERFLOW = 20
POOL_TIMEOUT_S = 10.0


def make_engine(
    database_url: str,
    *,
    echo: bool = False,
    pool_size: int = DEFAULT_POOL_SIZE,
    max_overflow: int = DEFAULT_MAX_OVERFLOW,
    sqlite_synchronous: Literal["full", "normal"] = "full",
) -> Engine:
    """An engine for ``database_url`` (SQLite in WAL mode with foreign keys on, or PostgreSQL).

    ``sqlite_synchronous``: SQLite's ``synchronous`` pragma (`Settings.sqlite_synchronous`).

    PostgreSQL connections are checked before use (``pool_pre_ping``), so a restarted server
    costs the requests in flight a 503 and the next ones find fresh connections.
    """
    pool = {"pool_size": pool_size, "max_overflow": max_overflow, "pool_timeout": POOL_TIMEOUT_S}
    if database_url.startswith("sqlite"):
        if ":memory:" in database_url or database_url in ("sqlite://", "sqlite:///"):
            pool = {}  # one shared in-memory connection: SQLAlchemy's own pool choice
        engine = create_engine(
            database_url, echo=echo, connect_args={"check_same_thread": False}, **pool
        )
        if sqlite_synchronous not in ("full", "normal"):
            raise ValueError(
                f"sqlite_synchronous must be full or normal, got {sqlite_synchronous!r}"
            )
        pragmas = functools.partial(_sqlite_pragmas, synchronous=sqlite_synchronous.upper())
        event.listen(engine, "connect", pragmas)
        event.listen(engine, "reset", _sqlite_end_open_transaction)
        return engine
    return create_engine(database_url, echo=echo, pool_pre_ping=True, **pool)


_WRITER_LOCKS: weakref.WeakKeyDictionary[Engine, threading.Lock] = weakref.WeakKeyDictionary()
_WRITER_LOCKS_GUARD = threading.Lock()


@contextlib.contextmanager
def one_writer(engine: Engine) -> Iterator[None]:
    """SQLite: this process's writers of a hot route take turns for the database.

    SQLite lets one transaction write at a time; the others wait in its busy handler, which
    sleeps and retries rather than queueing, so under 200 tablets some waited past the busy
    timeout (503, resent) while later ones got through. A lock in the process queues them
    instead and leaves only the other workers to race for the file. PostgreSQL: nothing
    (its row locks queue writers of the same row, and others do not wait at all).
    """
    if engine.dialect.name != "sqlite":
        yield
        return
    with _WRITER_LOCKS_GUARD:
        lock = _WRITER_LOCKS.setdefault(engine, threading.Lock())
    with lock:
        yield


@lru_cache
def get_engine() -> Engine:
    """The process's engine, built from the settings the first time it is asked for."""
    return make_engine(get_settings().database_url)


def get_db(request: Request) -> Iterator[Session]:
    """FastAPI dependency: one database session per request, on the app's engine.

    The request handler commits; services only add and flush, so a failed request leaves
    nothing half-written.
    """
    with Session(request.app.state.engine) as session:
        yield session
