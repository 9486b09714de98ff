"""Several worker processes on one database: one holds the robot link, all behave as one.

With ``STUDY_APP_WORKERS`` > 1 (``study-app serve --workers N``) every worker serves every
route, and nothing a request needs lives in one worker's memory only:

- login sessions and login throttling are rows (``login_session``, ``login_throttle``);
- **the robot link** is held by one worker at a time, the holder of the ``worker_lease`` row
  named ``robot`` (taken with one conditional UPDATE, renewed every second, taken over by
  another worker when it has not been renewed for `LEASE_S`). Only the holder connects to the
  robot (remote controller or in-process simulator), handles its events and runs session steps;
- **robot steps** that arrive at another worker are handed over through ``forwarded_request``
  rows (``study_app.api.forwarding``): the holder replays the request through its own app (the
  login and CSRF checks run again there) and the waiting worker answers with the holder's reply;
- **the live view** of the other workers reads the holder's `RobotStatusRow` (connection status,
  the latest sample, a counter of session changes) ten times a second: `FollowerLink` looks to
  the routes like the holder's `RobotLink`.

Polling the database keeps this the same on SQLite and PostgreSQL; it costs one small query per
worker every 100 ms (status) and 50 ms (forwarded steps on the holder).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import os
import socket
import time
import uuid
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any

import anyio.to_thread
from sqlalchemy import delete, or_, text, update
from sqlalchemy.engine import Engine
from sqlalchemy.exc import IntegrityError
from sqlmodel import Session, col, select

from study_app.models import ForwardedRequest, RobotStatusRow, WorkerLease
from study_app.robot.link.interface import RobotClient, RobotError, RobotEvent, TaskSpec
from study_app.robot.types import Condition
from study_app.services.robot_link import RobotLink, RobotUnavailableError

logger = logging.getLogger(__name__)

ROBOT_LEASE = "robot"
LEASE_S = 3.0  # a holder silent this long is replaced
RENEW_EVERY_S = 1.0
MIRROR_EVERY_S = 0.1  # status row written / read at 10 Hz
HEARTBEAT_S = 1.0  # ...and rewritten unchanged at least this often (well within HOLDER_SILENT_S)
HOLDER_SILENT_S = 3.0  # a status row older than this: the holder is gone
# A follower reads the status row at 10 Hz only while someone looks: a live view or long poll
# subscribed, or its status asked for within FOLLOWER_WATCHED_S; else every
# FOLLOWER_IDLE_READ_S (its 10 reads a second were a good part of an idle server's CPU, taken
# from the tablets under load). The status a first look finds is at most that old.
FOLLOWER_WATCHED_S = 10.0
FOLLOWER_IDLE_READ_S = 0.5
FORWARD_POLL_S = 0.05  # the first polls of a forwarded step's answer; then slower
FORWARD_POLL_MAX_S = 0.5  # a long step costs the database at most 2 reads a second
# The holder looks for forwarded steps every FORWARD_POLL_S while steps came within the last
# FORWARD_BUSY_S, else every FORWARD_IDLE_POLL_S (a first click after a pause waits <= 0.25 s).
FORWARD_BUSY_S = 10.0
FORWARD_IDLE_POLL_S = 0.25
FORWARD_TIMEOUT_S = 30.0


def worker_id() -> str:
    """This process's name in the lease and status rows (host, pid, a random part)."""
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:6]}"


# ----------------------------------------------------------------------------- the lease


def hold_lease(*, engine: Engine, holder: str, name: str = ROBOT_LEASE) -> bool:
    """Take or renew the lease ``name`` for ``holder``; True while ``holder`` has it."""
    now = time.time()
    with Session(engine) as db:
        if db.get(WorkerLease, name) is None:
            with contextlib.suppress(IntegrityError):  # another worker made it first
                db.add(WorkerLease(name=name, holder=None, expires_at_s=0.0))
                db.commit()
            db.rollback()
        result = db.exec(
            update(WorkerLease)
            .where(
                col(WorkerLease.name) == name,
                or_(col(WorkerLease.holder) == holder, col(WorkerLease.expires_at_s) < now),
            )
            .values(holder=holder, expires_at_s=now + LEASE_S)
        )
        db.commit()
        return bool(result.rowcount == 1)


def release_lease(*, engine: Engine, holder: str, name: str = ROBOT_LEASE) -> None:
    """Give the lease up at shutdown, so another worker takes over at once."""
    with Session(engine) as db:
        db.exec(
            update(WorkerLease)
            .where(col(WorkerLease.name) == name, col(WorkerLease.holder) == holder)
            .values(holder=None, expires_at_s=0.0)
        )
        db.commit()


# ----------------------------------------------------------------------------- status mirror


def _write_status(
    engine: Engine,
    *,
    holder: str,
    status: dict[str, Any] | None,
    sample: dict[str, Any] | None,
    sessions: list[int | None],
) -> None:
    with Session(engine) as db:
        row = db.get(RobotStatusRow, 1)
        if row is None:
            row = RobotStatusRow(id=1)
        row.holder = holder
        if status is not None:
            row.status = status
        if sample is not None:
            row.sample = sample
            row.sample_seq += 1
        if sessions:
            row.session_seq += len(sessions)
            row.session_id = sessions[-1] if len(set(sessions)) == 1 else None
        row.updated_at_s = time.time()
        db.add(row)
        try:
            db.commit()
        except IntegrityError:  # two holders for a moment: the next write wins
            db.rollback()


def _same_status(a: dict[str, Any] | None, b: dict[str, Any] | None) -> bool:
    """Equal but for the age of the last robot event, which changes on every read."""
    if a is None or b is None:
        return a is b
    return {**a, "last_event_age_s": None} == {**b, "last_event_age_s": None}


async def publish_status(link: RobotLink, *, engine: Engine, holder: str) -> None:
    """Holder side: mirror the link's live messages into the status row, at most 10 Hz.

    An interval with no sample, no session change and the same status (but for the last
    event's age) writes nothing, unless the row is `HEARTBEAT_S` old: an idle holder wrote
    the row 10 times a second, a write transaction that on SQLite every tablet's answer had
    to wait for (the load benchmark: an idle two-worker server used 27 % of a core).
    """
    queue = link.subscribe()
    written: dict[str, Any] | None = None
    written_at = -HEARTBEAT_S
    try:
        while True:
            status: dict[str, Any] | None = link.status()
            sample: dict[str, Any] | None = None
            sessions: list[int | None] = []
            deadline = time.monotonic() + MIRROR_EVERY_S
            while (remaining := deadline - time.monotonic()) > 0:
                try:
                    message = await asyncio.wait_for(queue.get(), remaining)
                except TimeoutError:
                    break
                kind = message.get("type")
                if kind == "status":
                    status = message
                elif kind == "sample":
                    sample = message  # only the newest sample of the interval
                elif kind == "session":
                    sessions.append(message.get("session_id"))
            if (
                sample is None
                and not sessions
                and _same_status(status, written)
                and time.monotonic() - written_at < HEARTBEAT_S
            ):
                continue
            try:
                write = functools.partial(
                    _write_status,
                    engine,
                    holder=holder,
                    status=status,
                    sample=sample,
                    sessions=sessions,
                )
                await anyio.to_thread.run_sync(write)
                written, written_at = status, time.monotonic()
            except Exception:  # a database outage: try again next interval
                logger.warning("could not write the robot status row", exc_info=True)
                await asyncio.sleep(MIRROR_EVERY_S)
    finally:
        link.unsubscribe(queue)


class _NoRobot(RobotClient):
    """The robot of a worker that does not hold the link: never connected, refuses commands."""

    @property
    def connected(self) -> bool:
        return False

    async def connect(self) -> None:
        return None

    async def close(self) -> None:
        return None

    def _refuse(self) -> RobotError:
        return RobotError("another worker holds the robot link")

    async def configure(self, condition: Condition) -> dict[str, Any]:
        raise self._refuse()

    async def go_to(self, place: str) -> dict[str, Any]:
        raise self._refuse()

    async def start_task(self, task: TaskSpec) -> dict[str, Any]:
        raise self._refuse()

    async def heartbeat(self) -> dict[str, Any]:
        raise self._refuse()

    async def stop(self) -> dict[str, Any]:
        raise self._refuse()

    async def events(self) -> AsyncIterator[RobotEvent]:
        await asyncio.Event().wait()  # never: this robot sends nothing
        return
        yield  # pragma: no cover - makes this an async generator


class FollowerLink(RobotLink):
    """A worker's view of the robot link another worker holds: status and live view from the
    status row; commands refused (robot steps are forwarded to the holder before they get here).
    """

    def __init__(self, *, engine: Engine) -> None:
        super().__init__(client=_NoRobot(), engine=engine)
        self._row_status: dict[str, Any] = {}
        self._row_holder: str | None = None
        self._row_age_s: float | None = None
        self._sample_seq = -1
        self._session_seq = -1
        self._asked_at = float("-inf")  # when `status` was last asked for (monotonic)

    async def start(self) -> None:
        if self._started:
            return
        self._started = True
        self._loop = asyncio.get_running_loop()
        self._tasks.append(self._loop.create_task(self._follow()))

    @property
    def connected(self) -> bool:
        return bool(self.status()["connected"])

    def status(self) -> dict[str, Any]:
        self._asked_at = time.monotonic()  # someone looks: read the row at 10 Hz for a while
        return self._mirrored_status()

    def _mirrored_status(self) -> dict[str, Any]:
        silent = self._row_age_s is None or self._row_age_s > HOLDER_SILENT_S
        if silent:
            return {
                "type": "status",
                "connected": False,
                "state": "disconnected",
                "last_event_age_s": None,
                "controller": None,
                "activity": None,
                "place": None,
                "task_ref": None,
                "task_id": None,
                "session_id": None,
                "error": "no worker holds the robot link (the one that did stopped answering)",
            }
        return {**self._row_status, "type": "status"}

    def call(self, command: Callable[[], Awaitable[dict[str, Any]]]) -> dict[str, Any]:
        raise RobotUnavailableError(
            f"this worker does not hold the robot link ({self._row_holder or 'nobody'} does)"
        )

    def _read(self) -> RobotStatusRow | None:
        with Session(self.engine) as db:
            row = db.exec(select(RobotStatusRow).where(RobotStatusRow.id == 1)).first()
            if row is not None:
                db.expunge(row)
            return row

    def watched(self) -> bool:
        """Someone looks at the robot through this worker (see `FOLLOWER_WATCHED_S`)."""
        return (
            bool(self._subscribers or self._session_subscribers)
            or time.monotonic() - self._asked_at < FOLLOWER_WATCHED_S
        )

    async def _follow(self) -> None:
        ticks = 0
        read_at = float("-inf")
        while True:
            await asyncio.sleep(MIRROR_EVERY_S)
            ticks += 1
            if not self.watched() and time.monotonic() - read_at < FOLLOWER_IDLE_READ_S:
                if self._row_age_s is not None:
                    self._row_age_s += MIRROR_EVERY_S
                continue
            read_at = time.monotonic()
            try:
                row = await anyio.to_thread.run_sync(self._read)
            except Exception:  # a database outage: the status shows the holder silent
                logger.debug("reading the robot status row failed", exc_info=True)
                row = None
            if row is not None:
                self._row_status = dict(row.status)
                self._row_holder = row.holder
                self._row_age_s = max(0.0, time.time() - row.updated_at_s)
                if row.sample is not None and row.sample_seq != self._sample_seq:
                    if self._sample_seq >= 0:
                        self.last_sample = row.sample.get("sample")
                        self.broadcast(dict(row.sample))
                    self._sample_seq = row.sample_seq
                if row.session_seq != self._session_seq:
                    if self._session_seq >= 0:
                        self.broadcast({"type": "session", "session_id": row.session_id})
                    self._session_seq = row.session_seq
            elif self._row_age_s is not None:
                self._row_age_s += MIRROR_EVERY_S
            if ticks % 5 == 0:  # twice a second, like the holder's status ticker
                self.broadcast(self._mirrored_status())


# ----------------------------------------------------------------------------- forwarded steps


def enqueue_request(
    *,
    engine: Engine,
    method: str,
    path: str,
    query: str,
    headers: list[list[str]],
    body: bytes,
) -> int:
    with Session(engine) as db:
        row = ForwardedRequest(
            method=method,
            path=path,
            query=query,
            headers=headers,
            body=body,
            created_at_s=time.time(),
        )
        db.add(row)
        db.commit()
        assert row.id is not None
        return row.id


def take_result(*, engine: Engine, request_id: int) -> ForwardedRequest | None:
    """The answered request (deleted from the table), or None while it is not answered."""
    with Session(engine) as db:
        row = db.get(ForwardedRequest, request_id)
        if row is None or row.state != "done":
            return None
        db.expunge(row)
        db.exec(delete(ForwardedRequest).where(col(ForwardedRequest.id) == request_id))
        db.commit()
        return row


NOT_TAKEN = "not taken"
HOLDER_GONE = "holder gone"


def give_up(*, engine: Engine, request_id: int, pending_too: bool = True) -> str | None:
    """Withdraw a request no live worker will answer, and say why: `NOT_TAKEN` (still waiting,
    withdrawn only with ``pending_too``) or `HOLDER_GONE` (the worker that took it no longer
    holds the lease, or the row was cleared). None while a live holder runs it or has answered.
    """
    with Session(engine) as db:
        row = db.get(ForwardedRequest, request_id)
        if row is None:
            return HOLDER_GONE  # cleared as stale after its taker died
        if row.state == "done" or (row.state == "pending" and not pending_too):
            return None
        if row.state == "running" and _holds_lease(db, row.taken_by):
            return None
        withdrawn = db.exec(
            delete(ForwardedRequest).where(
                col(ForwardedRequest.id) == request_id, col(ForwardedRequest.state) == row.state
            )
        )
        db.commit()
        if withdrawn.rowcount != 1:
            return None  # answered or taken meanwhile: look again
        return NOT_TAKEN if row.state == "pending" else HOLDER_GONE


def _holds_lease(db: Session, holder: str | None, name: str = ROBOT_LEASE) -> bool:
    lease = db.get(WorkerLease, name)
    return (
        holder is not None
        and lease is not None
        and lease.holder == holder
        and lease.expires_at_s > time.time()
    )


PURGE_EVERY_S = 5.0
_last_purge: dict[int, float] = {}  # by engine: when stale forwarded requests were last deleted
_OLDEST_PENDING = text(
    f"SELECT id FROM {ForwardedRequest.__tablename__} "
    "WHERE state = 'pending' AND created_at_s >= :stale ORDER BY id LIMIT 1"
)


def claim_next(*, engine: Engine, holder: str) -> ForwardedRequest | None:
    """Holder side: the oldest waiting request, marked taken (None when there is none)."""
    with Session(engine) as db:
        stale = time.time() - FORWARD_TIMEOUT_S
        # The holder asks 20 times a second: purging on every call was a write transaction
        # each time (on SQLite, one the tablets' answers waited for). Stale requests (their
        # worker has answered 503) are never claimed; they are deleted every PURGE_EVERY_S.
        if time.monotonic() - _last_purge.get(id(engine), -PURGE_EVERY_S) >= PURGE_EVERY_S:
            db.exec(delete(ForwardedRequest).where(col(ForwardedRequest.created_at_s) < stale))
            db.commit()
            _last_purge[id(engine)] = time.monotonic()
        # Nearly every poll finds nothing: one prepared statement says so, without building an
        # ORM query (that was most of an idle holder's CPU, taken from the tablets under load).
        found = db.execute(_OLDEST_PENDING, {"stale": stale}).first()
        if found is None:
            return None
        row = db.get(ForwardedRequest, int(found[0]))
        if row is None:  # purged in between
            return None
        taken = db.exec(
            update(ForwardedRequest)
            .where(col(ForwardedRequest.id) == row.id, col(ForwardedRequest.state) == "pending")
            .values(state="running", taken_by=holder)
        )
        db.commit()
        if taken.rowcount != 1:
            return None
        db.refresh(row)
        db.expunge(row)
        return row


def answer_request(
    *, engine: Engine, request_id: int, status: int, headers: list[list[str]], body: bytes
) -> None:
    """Holder side: store the answer; the request's headers (its cookie) and body are cleared."""
    with Session(engine) as db:
        db.exec(
            update(ForwardedRequest)
            .where(col(ForwardedRequest.id) == request_id)
            .values(
                state="done",
                headers=[],
                body=b"",
                response_status=status,
                response_headers=headers,
                response_body=body,
            )
        )
        db.commit()
