"""SQLite: the participants' writes of one worker committed together (group commit).

SQLite writes one transaction at a time, for every process on the file. With one transaction
per request, 200 tablets' answers queued for the write lock one by one, and each turn paid for
a whole transaction: taking the lock (the other worker's writers sleep in SQLite's busy handler
and retry), the thread's hand-offs of the GIL around every statement while holding the lock,
and the commit's write to disk. The answer route held about 0.6 of a bare insert's throughput
in the load benchmark (``benchmarks/load_answers.py``), most of the time spent waiting, not
working.

Here one thread per worker process and database takes the waiting writes (open, answer,
submit) in arrival order, up to `MAX_BATCH` at a time, and runs them in ONE transaction: each
request in a savepoint of its own, then one commit for all. So:

* durability is unchanged: a request is answered only after the commit that holds its write
  (``synchronous=FULL`` still waits for the disk), and a failed commit fails every request of
  its batch (nothing of them was kept; the page resends on a 503);
* a request refused (403, 409, 422, a bad body) rolls back to its savepoint: only its own
  writes are undone, the others of the batch are kept;
* the batch starts with ``BEGIN IMMEDIATE``: it holds the write lock from its first read, so
  every read of the batch sees the latest commit (no stale read to guard against), and the
  requests of a batch see each other's writes in order, as if one after the other.

PostgreSQL writes in parallel (row locks): its routes keep one transaction per request.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import queue
import threading
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from sqlalchemy.engine import Engine
from sqlmodel import Session

from study_app.db import one_writer

T = TypeVar("T")
logger = logging.getLogger(__name__)

# Enough to take a class's burst in a few turns; few enough that the other worker's batch (and
# the first request of this one) does not wait long behind it.
MAX_BATCH = 32
# The thread ends after this long without a write (and starts again with the next one), so an
# app that is closed (the tests make many) leaves no thread behind holding its engine.
IDLE_EXIT_S = 2.0
_SAVEPOINT = "one_request"

# A write: runs in the batch's session, returns the request's answer or raises its error.
Write = Callable[..., Any]


@dataclass(frozen=True)
class _Job:
    write: Write
    args: tuple[Any, ...]
    loop: asyncio.AbstractEventLoop
    future: asyncio.Future[Any]


class GroupCommitter:
    """The batching writer thread of one engine (see the module's docstring)."""

    def __init__(self, engine: Engine) -> None:
        if engine.dialect.name != "sqlite":
            raise ValueError("group commit is for SQLite; PostgreSQL writes in parallel")
        self._engine = engine
        self._jobs: queue.SimpleQueue[_Job] = queue.SimpleQueue()
        self._guard = threading.Lock()
        self._running = False
        self.thread: threading.Thread | None = None  # the writer thread serving now, or last
        self.batches = 0  # committed or failed transactions, for the tests and the curious

    async def run(self, write: Write, *args: Any) -> Any:
        """``write(db, *args)`` in the next batch; its result once the batch is committed."""
        loop = asyncio.get_running_loop()
        future: asyncio.Future[Any] = loop.create_future()
        self._jobs.put(_Job(write=write, args=args, loop=loop, future=future))
        with self._guard:
            if not self._running:
                self._running = True
                self.thread = threading.Thread(
                    target=self._serve, name="sqlite-group-commit", daemon=True
                )
                self.thread.start()
        return await future

    def _serve(self) -> None:
        while True:
            try:
                first = self._jobs.get(timeout=IDLE_EXIT_S)
            except queue.Empty:
                with self._guard:
                    if self._jobs.empty():  # else a write came in just now: go on serving
                        self._running = False
                        return
                continue
            batch = [first]
            while len(batch) < MAX_BATCH:
                try:
                    batch.append(self._jobs.get_nowait())
                except queue.Empty:
                    break
            self._commit(batch)

    def _commit(self, batch: list[_Job]) -> None:
        outcomes: list[tuple[_Job, Any, BaseException | None]] = []
        try:
            with Session(self._engine) as db, one_writer(self._engine):
                connection = db.connection()
                # The driver would begin a deferred transaction at the first write; take the
                # write lock now, so that the batch's reads are never older than its writes.
                connection.exec_driver_sql("BEGIN IMMEDIATE")
                for job in batch:
                    connection.exec_driver_sql(f"SAVEPOINT {_SAVEPOINT}")
                    try:
                        value = job.write(db, *job.args)
                        db.flush()
                    except Exception as error:  # this request's answer: only its writes undone
                        connection.exec_driver_sql(f"ROLLBACK TO {_SAVEPOINT}")
                        # the session's copies may hold what was just undone
                        db.expunge_all()
                        outcomes.append((job, None, error))
                    else:
                        outcomes.append((job, value, None))
                    connection.exec_driver_sql(f"RELEASE {_SAVEPOINT}")
                db.commit()
        except BaseException as error:  # nothing of the batch was kept: every request says so
            self.batches += 1
            for job in batch:
                _settle(job, None, error)
            if not isinstance(error, Exception):
                raise
            return
        self.batches += 1
        for job, value, failure in outcomes:
            _settle(job, value, failure)


def _settle(job: _Job, value: Any, error: BaseException | None) -> None:
    def settle() -> None:
        if job.future.done():  # the request was cancelled (client gone): its write stands
            return
        if error is None:
            job.future.set_result(value)
        else:
            job.future.set_exception(error)

    with contextlib.suppress(RuntimeError):  # its event loop is closed: nobody is waiting
        job.loop.call_soon_threadsafe(settle)


_COMMITTERS: weakref.WeakKeyDictionary[Engine, GroupCommitter] = weakref.WeakKeyDictionary()
_COMMITTERS_GUARD = threading.Lock()


def committer_of(engine: Engine) -> GroupCommitter:
    """The process's group committer of ``engine`` (a SQLite engine)."""
    with _COMMITTERS_GUARD:
        committer = _COMMITTERS.get(engine)
        if committer is None:
            committer = _COMMITTERS[engine] = GroupCommitter(engine)
        return committer
