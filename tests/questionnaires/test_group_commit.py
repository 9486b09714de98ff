"""SQLite's group commit of the participants' writes (``api/group_commit.py``), on a real file.

The batches are made deterministic by holding SQLite's write lock from a second connection:
the committer's first batch waits for it in ``BEGIN IMMEDIATE``, and what is sent meanwhile
queues up as the next batch.
"""

from __future__ import annotations

import asyncio
import contextlib
import sqlite3
import time
from collections.abc import Iterator
from typing import Any

import pytest
from sqlalchemy import event, text
from sqlalchemy.engine import Engine
from sqlalchemy.exc import IntegrityError
from sqlmodel import Session

from study_app.api import group_commit
from study_app.api.group_commit import GroupCommitter
from study_app.db import make_engine

BLOCKED_S = 0.3


@pytest.fixture
def engine(sqlite_url: str) -> Iterator[Engine]:
    engine = make_engine(sqlite_url)
    with engine.begin() as connection:
        connection.execute(text("CREATE TABLE probe_parent (k TEXT PRIMARY KEY)"))
        connection.execute(
            text(
                "CREATE TABLE probe (k TEXT PRIMARY KEY, v INTEGER NOT NULL, parent TEXT "
                "REFERENCES probe_parent (k) DEFERRABLE INITIALLY DEFERRED)"
            )
        )
    yield engine
    engine.dispose()


@contextlib.contextmanager
def write_lock_held(engine: Engine) -> Iterator[None]:
    """Another connection holds the database's write lock until the block ends."""
    path = engine.url.database
    assert path is not None
    other = sqlite3.connect(path, isolation_level=None)
    other.execute("BEGIN IMMEDIATE")
    try:
        yield
    finally:
        other.execute("ROLLBACK")
        other.close()


def put(db: Session, k: str, v: int, parent: str | None = None) -> int:
    db.execute(
        text("INSERT INTO probe (k, v, parent) VALUES (:k, :v, :p)"), {"k": k, "v": v, "p": parent}
    )
    return v


def put_then_refuse(db: Session, k: str) -> int:
    put(db, k, 99)
    raise ValueError(f"{k} refused after writing")


def increment(db: Session, k: str) -> int:
    v = int(db.execute(text("SELECT v FROM probe WHERE k = :k"), {"k": k}).scalar_one()) + 1
    db.execute(text("UPDATE probe SET v = :v WHERE k = :k"), {"k": k, "v": v})
    return v


def stored(engine: Engine) -> dict[str, int]:
    with engine.connect() as connection:
        return {k: v for k, v in connection.execute(text("SELECT k, v FROM probe"))}


async def batch_behind_the_lock(
    engine: Engine, committer: GroupCommitter, writes: list[tuple[Any, ...]]
) -> list[Any]:
    """A first write that waits for the lock, then ``writes`` sent while it waits: they are the
    next batch. Returns their results (exceptions as values)."""
    with write_lock_held(engine):
        first = asyncio.ensure_future(committer.run(put, "first", 0))
        await asyncio.sleep(BLOCKED_S)  # the committer took `first` and waits in BEGIN
        rest = [asyncio.ensure_future(committer.run(*w)) for w in writes]
        await asyncio.sleep(0.05)
    assert await first == 0
    return await asyncio.gather(*rest, return_exceptions=True)


def test_a_refused_request_undoes_only_its_own_writes(engine: Engine) -> None:
    committer = GroupCommitter(engine)
    writes = [(put, "a", 1), (put_then_refuse, "b"), (put, "c", 3)]
    results = asyncio.run(batch_behind_the_lock(engine, committer, writes))
    assert results[0] == 1 and results[2] == 3
    assert isinstance(results[1], ValueError) and "b refused" in str(results[1])
    assert stored(engine) == {"first": 0, "a": 1, "c": 3}  # b's row was rolled back
    assert committer.batches == 2  # a, b and c were one transaction


def test_the_requests_of_a_batch_see_each_others_writes_in_order(engine: Engine) -> None:
    committer = GroupCommitter(engine)
    writes = [(put, "n", 10), (increment, "n"), (increment, "n")]
    results = asyncio.run(batch_behind_the_lock(engine, committer, writes))
    assert results == [10, 11, 12]
    assert stored(engine)["n"] == 12 and committer.batches == 2


def test_a_failed_commit_fails_every_request_of_its_batch_and_keeps_none(engine: Engine) -> None:
    # The orphan's foreign key is checked at COMMIT (deferred): its savepoint is released, then
    # the commit fails - and so the two good writes of the same batch were not kept either.
    committer = GroupCommitter(engine)
    writes = [(put, "a", 1), (put, "orphan", 2, "no-such-parent"), (put, "c", 3)]
    results = asyncio.run(batch_behind_the_lock(engine, committer, writes))
    assert all(isinstance(r, IntegrityError) for r in results), results
    assert stored(engine) == {"first": 0}
    # the committer goes on: the next write is its own batch and is kept
    assert asyncio.run(committer.run(put, "later", 4)) == 4
    assert stored(engine) == {"first": 0, "later": 4}


def test_a_request_is_answered_only_after_its_commit(engine: Engine) -> None:
    commits: list[float] = []
    event.listen(engine, "commit", lambda _connection: commits.append(time.monotonic()))
    committer = GroupCommitter(engine)

    async def answered_at() -> float:
        await committer.run(put, "x", 1)
        return time.monotonic()

    at = asyncio.run(answered_at())
    assert commits and commits[0] <= at
    assert stored(engine) == {"x": 1}


def test_the_thread_ends_when_idle_and_comes_back(
    engine: Engine, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(group_commit, "IDLE_EXIT_S", 0.1)
    committer = GroupCommitter(engine)
    # this committer's own thread: other tests' committers (other engines) may be ending
    # theirs meanwhile, so a count of all writer threads is not this one's (it flaked in CI)
    assert asyncio.run(committer.run(put, "a", 1)) == 1
    first = committer.thread
    assert first is not None
    first.join(timeout=5)
    assert not first.is_alive()  # an idle app keeps no writer thread
    assert asyncio.run(committer.run(put, "b", 2)) == 2
    assert committer.thread is not first  # the next write started a new one
    assert stored(engine) == {"a": 1, "b": 2}


def test_postgresql_is_not_grouped() -> None:
    with pytest.raises(ValueError, match="SQLite"):
        GroupCommitter(make_engine("postgresql+psycopg://nobody@127.0.0.1:1/none"))


def test_a_connection_whose_commit_failed_goes_back_to_the_pool_rolled_back(
    engine: Engine,
) -> None:
    # SQLite keeps the transaction open after a failed COMMIT; SQLAlchemy's pool skipped its
    # rollback then, and the next user of the connection saw (and could commit) those writes.
    with Session(engine) as db:
        put(db, "orphan", 1, "no-such-parent")
        with pytest.raises(IntegrityError):
            db.commit()
    assert stored(engine) == {}
    with Session(engine) as db:
        put(db, "fine", 2)
        db.commit()
    assert stored(engine) == {"fine": 2}
