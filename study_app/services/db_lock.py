"""Who uses a database: every serving app holds a shared lock on it, a restore takes it alone.

``restore`` replaces the database under a running server otherwise: SQLite's file is renamed
away while the server keeps the old one open (every answer after that is written to a file
nobody reads again), PostgreSQL's tables are dropped under open sessions. So the app holds a
shared lock from start-up to shut-down (several workers share it), and `exclusive` - what
restore holds while it works - is refused while any server holds one, naming the processes.

* SQLite: ``flock`` on ``<database>.lock`` beside the file (the lock goes with the process:
  a server that is killed frees it).
* PostgreSQL: a session-level advisory lock on the database, on a connection kept open for it
  (the same: a server whose connection ends frees it).
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sqlalchemy import text
from sqlalchemy.engine import Connection, Engine, make_url

from study_app.db import make_engine

# pg_advisory_lock's key: "study_app" in the 64-bit space every lock of the database shares.
ADVISORY_KEY = int.from_bytes(b"studyapp", "big") & 0x7FFF_FFFF_FFFF_FFFF
STOP_HINT = (
    "stop the server first (Ctrl+C in the terminal that runs `study-app serve`, or stop its "
    "service), then restore"
)


class DatabaseInUseError(RuntimeError):
    """The database is in use by a server (for a restore) or by a restore (for a server)."""


def lock_path(database_url: str) -> Path | None:
    """The lock file of a SQLite database (None for other engines and in-memory databases)."""
    url = make_url(database_url)
    if url.get_backend_name() != "sqlite" or not url.database or url.database == ":memory:":
        return None
    database = Path(url.database)
    return database.with_name(database.name + ".lock")


def _pids_holding(path: Path) -> list[int]:
    """Processes with ``path`` open (Linux /proc; empty elsewhere): who to stop."""
    pids = []
    for fd_dir in Path("/proc").glob("[0-9]*/fd"):
        try:
            if any(os.readlink(fd) == str(path) for fd in fd_dir.iterdir()):
                pids.append(int(fd_dir.parent.name))
        except OSError:  # gone, or not ours to read
            continue
    return sorted(p for p in pids if p != os.getpid())


def _postgres_holders(connection: Connection) -> list[str]:
    rows = connection.execute(
        text(
            "SELECT a.pid, a.application_name, a.client_addr FROM pg_locks l "
            "JOIN pg_stat_activity a ON a.pid = l.pid "
            "WHERE l.locktype = 'advisory' AND l.granted "
            "AND ((l.classid::bigint << 32) | l.objid::bigint) = :key AND a.pid <> pg_backend_pid()"
        ),
        {"key": ADVISORY_KEY},
    )
    return [
        f"backend {pid}" + (f" ({name})" if name else "") + (f" from {addr}" if addr else "")
        for pid, name, addr in rows
    ]


@dataclass
class ServerLock:
    """The shared lock a serving app holds; `release` at shut-down."""

    database_url: str
    _file: Any = None
    _engine: Engine | None = None
    _connection: Connection | None = field(default=None, repr=False)

    def release(self) -> None:
        if self._file is not None:
            self._file.close()  # closing the descriptor drops the flock
            self._file = None
        if self._connection is not None:
            self._connection.close()
            self._connection = None
        if self._engine is not None:
            self._engine.dispose()
            self._engine = None


def hold_for_server(database_url: str) -> ServerLock:
    """Take the shared lock of a server; `DatabaseInUseError` while a restore runs."""
    held = ServerLock(database_url)
    path = lock_path(database_url)
    if path is not None:
        handle = path.open("a")
        try:
            fcntl.flock(handle, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            handle.close()
            raise DatabaseInUseError(
                f"a restore is replacing {path.with_suffix('')} right now; start the server "
                "when it is done"
            ) from exc
        held._file = handle
        return held
    if make_url(database_url).get_backend_name() == "postgresql":
        engine = make_engine(database_url, pool_size=1)
        connection = engine.connect()
        got = connection.execute(
            text("SELECT pg_try_advisory_lock_shared(:key)"), {"key": ADVISORY_KEY}
        ).scalar()
        connection.commit()
        if not got:
            connection.close()
            engine.dispose()
            raise DatabaseInUseError(
                "a restore is replacing the database right now; start the server when it is done"
            )
        held._engine, held._connection = engine, connection
    return held


@contextmanager
def exclusive(database_url: str) -> Iterator[None]:
    """Hold the database alone (a restore); `DatabaseInUseError` naming who serves it."""
    path = lock_path(database_url)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("a") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError as exc:
                pids = _pids_holding(path)
                who = f" (process {', '.join(map(str, pids))})" if pids else ""
                raise DatabaseInUseError(
                    f"a server is using {path.with_suffix('')}{who}: {STOP_HINT}"
                ) from exc
            yield
        return
    if make_url(database_url).get_backend_name() != "postgresql":
        yield
        return
    engine = make_engine(database_url, pool_size=1)
    try:
        with engine.connect() as connection:
            got = connection.execute(
                text("SELECT pg_try_advisory_lock(:key)"), {"key": ADVISORY_KEY}
            ).scalar()
            if not got:
                holders = _postgres_holders(connection)
                who = f" ({'; '.join(holders)})" if holders else ""
                raise DatabaseInUseError(f"a server is using the database{who}: {STOP_HINT}")
            connection.commit()
            try:
                yield
            finally:
                connection.execute(text("SELECT pg_advisory_unlock(:key)"), {"key": ADVISORY_KEY})
                connection.commit()
    finally:
        engine.dispose()
