"""An idle pair of workers leaves the database alone: no status write without news but the
heartbeat, and no purge on every poll (each was a write transaction the tablets waited for)."""

from __future__ import annotations

import asyncio
import time
from typing import Any

import pytest
from sqlmodel import Session

from study_app.db import make_engine
from study_app.models import ForwardedRequest
from study_app.services import workers


class _QuietLink:
    """What `publish_status` reads of a robot link: a status whose event age keeps growing."""

    def __init__(self) -> None:
        self.queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue()
        self.started = time.monotonic()

    def status(self) -> dict[str, Any]:
        age = round(time.monotonic() - self.started, 2)
        return {"type": "status", "state": "connected", "last_event_age_s": age}

    def subscribe(self) -> asyncio.Queue[dict[str, Any]]:
        return self.queue

    def unsubscribe(self, _queue: object) -> None:
        pass


def test_an_idle_holder_rewrites_its_status_row_only_as_a_heartbeat(
    sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    engine = make_engine(sqlite_url)
    writes: list[dict[str, Any] | None] = []
    real_write = workers._write_status

    def counted(*args: Any, **kwargs: Any) -> None:
        writes.append(kwargs["status"])
        real_write(*args, **kwargs)

    monkeypatch.setattr(workers, "_write_status", counted)
    link = _QuietLink()

    async def run() -> None:
        task = asyncio.create_task(
            workers.publish_status(link, engine=engine, holder="h")  # type: ignore[arg-type]
        )
        await asyncio.sleep(1.5)  # 15 intervals of 0.1 s
        quiet = len(writes)
        link.queue.put_nowait({"type": "status", "state": "stale", "last_event_age_s": 9.0})
        await asyncio.sleep(0.3)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert 1 <= quiet <= 3, f"{quiet} writes in 1.5 s of an idle holder"
        assert any(w is not None and w["state"] == "stale" for w in writes[quiet:])

    asyncio.run(run())
    engine.dispose()


def test_a_stale_forwarded_step_is_never_claimed(sqlite_url: str) -> None:
    engine = make_engine(sqlite_url)
    with Session(engine) as db:
        db.add(
            ForwardedRequest(
                method="POST",
                path="/api/sessions/1/start",
                headers=[],
                body=b"",
                created_at_s=time.time() - workers.FORWARD_TIMEOUT_S - 1,
            )
        )
        db.commit()
    workers._last_purge[id(engine)] = time.monotonic()  # as if purged a moment ago
    assert workers.claim_next(engine=engine, holder="h") is None
    fresh = workers.enqueue_request(
        engine=engine, method="POST", path="/api/sessions/1/start", query="", headers=[], body=b""
    )
    claimed = workers.claim_next(engine=engine, holder="h")
    assert claimed is not None and claimed.id == fresh
    engine.dispose()


def test_an_idle_holder_looks_for_forwarded_steps_less_often(
    sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from study_app.api.forwarding import Ownership

    engine = make_engine(sqlite_url)
    polls: list[float] = []

    def claim_none(**_kwargs: Any) -> None:
        polls.append(time.monotonic())

    monkeypatch.setattr(workers, "claim_next", claim_none)
    monkeypatch.setattr(workers, "FORWARD_BUSY_S", 0.2)  # quick polls for 0.2 s, then idle
    ownership = Ownership(object(), engine=engine, make_link=lambda: None)  # type: ignore[arg-type, return-value]

    async def run() -> None:
        task = asyncio.create_task(ownership._execute_forwarded())
        await asyncio.sleep(1.2)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(run())
    engine.dispose()
    # 20 a second before; now ~4 in the first 0.2 s, then 4 a second
    assert 3 <= len(polls) <= 12, len(polls)
    idle = [b - a for a, b in zip(polls, polls[1:], strict=False) if a - polls[0] > 0.3]
    assert idle and min(idle) >= workers.FORWARD_IDLE_POLL_S * 0.9


def test_a_follower_reads_the_status_row_often_only_while_someone_looks(
    sqlite_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    engine = make_engine(sqlite_url)
    follower = workers.FollowerLink(engine=engine)
    reads: list[float] = []
    real_read = follower._read

    def counted() -> Any:
        reads.append(time.monotonic())
        return real_read()

    monkeypatch.setattr(follower, "_read", counted)

    async def run() -> tuple[int, int, int]:
        await follower.start()
        await asyncio.sleep(1.5)  # nobody looks
        idle = len(reads)
        follower.status()  # a dashboard page asks
        await asyncio.sleep(1.0)
        asked = len(reads) - idle
        monkeypatch.setattr(workers, "FOLLOWER_WATCHED_S", 0.0)  # the look is over...
        queue = follower.subscribe()  # ...but a live view stays open
        await asyncio.sleep(1.0)
        live = len(reads) - idle - asked
        follower.unsubscribe(queue)
        await follower.close()
        return idle, asked, live

    idle, asked, live = asyncio.run(run())
    engine.dispose()
    # 10 reads a second before, whether anyone looked or not
    assert idle <= 1.5 / workers.FOLLOWER_IDLE_READ_S + 1, f"{idle} reads in 1.5 s unwatched"
    assert asked >= 7 and live >= 7, (asked, live)
